"""Identified plant parameters from identification runs (bags or simulations), and the parameter file.

ROS-free. The runs are the experiments of :mod:`~tail_identification.plan`, recorded
as bags (:meth:`IdentificationRun.from_bag`) or simulated (:meth:`IdentificationRun.from_record` of a
``tail_model.simulation.simulate`` result):

* ``clamped_<tail>`` (the rig description's ``clamped_tail`` is the other tail): a fixed-frequency amplitude
  sweep of the principal parametric resonance, then a free decay after the sweep's last step;
* ``coupled`` (no tail clamped): an amplitude sweep with both tails free.

Each run's kind comes from the rig description recorded with it (a bag's metadata), never from its
name. :func:`identify` turns them into :class:`Identification` -- every identified parameter as an
:class:`~tail_identification.estimates.Estimate` with its 95 % interval -- and
:func:`write_parameter_file` writes the :class:`~tail_common.parameters.PlantParameters` the plant
loads as is (``model_file``).

Which estimate goes where (choices where the dissertation is silent)
-----------------------------------------------------------
* **Frequencies.** The free decay of a clamped tail gives its *clamped* frequency
  ``W_i / 2 pi = sqrt(w_i^2 + k) / 2 pi`` (the tail ringing alone, the other held:
  :func:`~tail_identification.modal.free_decay`, zero-amplitude, undamped). The plant's
  ``natural_frequency_hz`` is the ODE's ``w_i / 2 pi = sqrt(W_i^2 - k) / 2 pi``, with k from the coupled
  sweep (:class:`~tail_identification.coupling_fit.CouplingFit`, interval by the delta method on the
  joint covariance of W_i^2 and k). The coupled linear modes (what a hammer test of the free pair
  measures) are reported too. Without a coupled run (method ``force_response`` or ``free_decay``) k
  is taken from the base parameter file and ``w_i = sqrt(W_i^2 - k_base)``: said in the file header.
* **Linear damping mu**: the free decay's (its lever arm is the whole decay; the sweep's mu has a short
  lever arm, README "Identification"). The coupling fit's clamped-tail models keep the sweep's own mu,
  consistent with the mq, alpha and eta fitted with it (:meth:`ClampedTail.model`).
* **mu_quadratic, alpha, eta**: the amplitude sweep's force-response fit (with the measured phase).
  ``free_decay`` alone gives mu and mu_quadratic (its alpha, from the backbone drift of a 10 ue decay, is
  too weak to use) and keeps alpha and eta from the base file.
* **Not identified here**: the actuator gains and the exciter conversion (``actuator_gain_ue_per_s2_v``,
  ``exciter_force_ue_per_s2_per_g``): from the base file.

Bad input (one-line :class:`~tail_common.errors.ConfigError`, nothing written): a bag without the
rig channels or the excitation segments or the metadata naming the rig configuration, samples lost in
recording (a gap in the sample stamps), a record that ends before its program, non-finite or clipped
strain (the conditioner's full scale from the recorded rig configuration), windows too short, a sweep
with no nontrivial response, and a set of runs that lacks an experiment the method needs.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
import tempfile
from typing import Iterable, Sequence

import numpy as np

from tail_common.config import from_mapping, unflatten
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters, load_plant_parameters, write_plant_parameters
from tail_common.rig_description import RigDescription
from tail_common.signal_fits import dominant_frequency_hz
from tail_excitation.programs import ExcitationProgram, program_from_mapping
from tail_model.rig import RigConfig
from tail_model.simulation import simulate

from .coupling_fit import ClampedTailModel, CouplingFit, coupled_sweep_points, fit_coupling
from .estimates import Estimate
from .force_response_fit import ForceResponseFit, fit_force_response, measurement_windows, sweep_points
from .modal import FreeDecay, free_decay

__all__ = ["METHODS", "gap_message", "run_kind", "check_kinds", "IdentificationRun", "ClampedTail", "identify_clamped",
           "identify_coupling", "Identification", "identify", "identify_bags", "write_parameter_file", "report_rows",
           "format_report", "ResponseComparison", "reproduce_response"]

#: What :func:`identify` can run: everything; or the clamped tests only, sweep + decay or decay alone.
METHODS = ("all", "force_response", "free_decay")
#: Samples skipped after the pluck that starts a free decay (the acquisition filter's step response).
DECAY_SKIP_SAMPLES = 20
#: Parameter names of the file, per tail, in the report's order.
TAIL_FIELDS = ("natural_frequency_hz", "linear_damping_per_s", "quadratic_damping_per_ue",
               "cubic_stiffness_per_s2_ue2", "parametric_gain_per_s2_g")
UNITS = {"natural_frequency_hz": "Hz", "linear_damping_per_s": "1/s", "quadratic_damping_per_ue": "1/ue",
         "cubic_stiffness_per_s2_ue2": "1/(s^2 ue^2)", "parametric_gain_per_s2_g": "1/(s^2 g)",
         "coupling_per_s2": "1/s^2"}


# -- the runs -------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class IdentificationRun:
    """One identification experiment's record: what :func:`identify` needs of a bag or a simulation.

    ``strain_ue`` (n, 2) columns (right, left); ``segments`` the excitation segments; ``rig`` the rig
    description it ran with (rate, acquisition filter, full scale, clamped tail); ``program`` the
    excitation program (for :func:`reproduce_response`); ``true_parameters`` the model the simulator ran
    and ``simulated_rig`` its rig configuration (a simulated bag's metadata: for reports and for
    re-running the same noise, never for identifying).
    """

    name: str
    t_s: np.ndarray
    strain_ue: np.ndarray
    base_accel_g: np.ndarray
    segments: tuple
    rig: RigDescription
    program: ExcitationProgram | None = None
    true_parameters: PlantParameters | None = None
    simulated_rig: RigConfig | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        if len(t) < 2:
            raise ConfigError(f"{self.name}: the record holds {len(t)} samples")
        period = 1.0 / self.rig.sample_rate_hz
        gaps = np.flatnonzero(np.abs(np.diff(t) - period) > 0.25 * period)
        if len(gaps):
            raise ConfigError(f"{self.name}: {gap_message(t, gaps, period)}")
        if not (np.all(np.isfinite(self.strain_ue)) and np.all(np.isfinite(self.base_accel_g))):
            raise ConfigError(f"{self.name}: the strain or base acceleration holds non-finite samples")
        ends = [s.end_ns for s in self.segments if s.end_ns > 0]
        if ends and t[-1] + period < 1e-9 * max(ends) - 0.5 * period:
            raise ConfigError(f"{self.name}: the record ends at {t[-1] + period:.4g} s, before its program "
                              f"({1e-9 * max(ends):.4g} s): too short, the run was cut off")

    @property
    def clamped_tail(self) -> str:
        """The tail held fixed, or ``'none'``."""
        return self.rig.clamped_tail

    @property
    def kind(self) -> str:
        """``clamped_right`` (right tail free, left clamped), ``clamped_left`` or ``coupled``."""
        return run_kind(self.clamped_tail)

    @property
    def full_scale_ue(self) -> float:
        """The strain channels' clipping level, ue."""
        return self.rig.strain_full_scale_ue

    @classmethod
    def from_record(cls, name: str, record, program: ExcitationProgram, rig: RigDescription,
                    true_parameters: PlantParameters | None = None,
                    simulated_rig: RigConfig | None = None) -> "IdentificationRun":
        """A run of ``program`` given as its samples.

        ``record`` is a :class:`~tail_common.run_record.RunRecord` or a
        ``tail_model.simulation.SimulationResult`` (anything with ``t_s``, ``strain_ue``, ``base_accel_g``).
        """
        return cls(name, record.t_s, record.strain_ue, record.base_accel_g, tuple(program.segments()), rig,
                   program, true_parameters, simulated_rig)

    @classmethod
    def from_bag(cls, path: str | os.PathLike) -> "IdentificationRun":
        """A recorded run: channels from :func:`~tail_bags.reader.read_bag`, rig from its metadata."""
        from tail_bags.reader import read_bag

        data = read_bag(path)
        name = f"bag {pathlib.Path(path)}"
        rig = recorded_rig_description(data.metadata, name)
        plant = _simulator_parameters(data.metadata)
        simulated = model = None
        if plant is not None:
            simulated = from_mapping(RigConfig, unflatten({k[4:]: v for k, v in plant.items() if k.startswith("rig.")}),
                                     where=f"{name}: rig")
            model = {k[6:]: v for k, v in plant.items() if k.startswith("model.")}
        true = from_mapping(PlantParameters, unflatten(model), where=f"{name}: model") if model else None
        program = data.metadata.get("excitation_program")
        if not data.segments:
            raise ConfigError(f"{name} holds no excitation segments (/excitation/segments was not recorded): the "
                              "sweep steps cannot be found")
        return cls(name, data.t_s, data.strain_ue, data.base_accel_g, tuple(data.segments), rig,
                   program_from_mapping(program) if program else None, true, simulated)


def gap_message(t_s: np.ndarray, gaps: np.ndarray, period_s: float) -> str:
    """The one line that refuses a record with gaps in its sample stamps (``gaps``: indices before each jump).

    A record is continuous data only between gaps: the fits (free decay, sweep windows, coupled sweep)
    assume uniform sampling, so a record with a gap is refused, never joined across it. It names the
    first missing sample's time, how many are missing there and in all, where they were lost and the fix.
    """
    first = int(gaps[0])
    first_missing_s = t_s[first] + period_s
    there = int(round((t_s[first + 1] - t_s[first]) / period_s)) - 1
    lost = int(round((t_s[-1] - t_s[0]) / period_s)) + 1 - len(t_s)
    if there < 1:  # (stamps off the sample grid, not a missing sample)
        return (f"its sample stamps leave the {period_s:g} s grid after t = {t_s[first]:.6g} s (next stamp "
                f"{t_s[first + 1]:.6g} s): not one rig's samples; record again")
    return (f"{lost} samples are missing inside the record in {len(gaps)} gap(s), the first at t = "
            f"{first_missing_s:.6g} s ({there} sample(s) missing there): lost between the target and the rig "
            "bridge (its /diagnostics lost_samples) or by the recorder, and the identification never treats a gap "
            "as continuous data; record the experiment again (through a bridge: a less loaded host or network; "
            "on the simulator: lockstep, or a larger recorder subscription_depth)")


def run_kind(clamped_tail: str) -> str:
    """The kind of an identification run whose rig clamps ``clamped_tail`` (``'none'``: ``coupled``)."""
    if clamped_tail not in ("none",) + TAILS:
        raise ConfigError(f"clamped_tail = {clamped_tail!r}; accepted: none, {', '.join(TAILS)}")
    return "coupled" if clamped_tail == "none" else f"clamped_{TAILS[1 - TAILS.index(clamped_tail)]}"


def recorded_rig_description(metadata: dict | None, name: str) -> RigDescription:
    """The rig description a bag's metadata holds (the recorder stores ``/rig/description``)."""
    doc = (metadata or {}).get("rig_description")
    if doc is None:
        raise ConfigError(f"{name} has no rig description in its metadata (rate, clamped tail, full scale): "
                          "record it with bag_recorder while the plant or bridge publishes /rig/description")
    return from_mapping(RigDescription, doc, where=f"{name}: rig description", require_all=False)


def _simulator_parameters(metadata: dict | None) -> dict | None:
    """The plant simulator's parameters in a simulated bag's metadata (the node with ``rig.*`` and ``model.*``)."""
    nodes = (metadata or {}).get("nodes", {})
    return next((n["parameters"] for n in nodes.values() if "rig.clamped_tail" in n.get("parameters", {})), None)


def check_kinds(kinds: Sequence[tuple[str, str]], method: str) -> dict:
    """``(name, kind)`` of the runs -> kind -> name; ConfigError if one is doubled or one the method needs missing."""
    if method not in METHODS:
        raise ConfigError(f"method = {method!r}; accepted: {', '.join(METHODS)}")
    out: dict = {}
    for name, kind in kinds:
        if kind in out:
            raise ConfigError(f"{name} and {out[kind]} are both {kind} runs; give one of each kind")
        out[kind] = name
    need = [f"clamped_{t}" for t in TAILS] + (["coupled"] if method == "all" else [])
    missing = [k for k in need if k not in out]
    if missing:
        have = ", ".join(f"{n} ({k})" for n, k in kinds) or "none"
        raise ConfigError(f"method {method} needs the {' and '.join(missing)} run(s); given: {have}")
    return out


# -- the clamped tests ------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ClampedTail:
    """One clamped tail's identification: its free decay and (method ``force_response``/``all``) sweep fit."""

    tail: str
    decay: FreeDecay
    sweep: ForceResponseFit | None

    @property
    def model(self) -> ClampedTailModel:
        """The clamped-tail model the coupling fit needs (W from the decay, the rest from the sweep)."""
        return ClampedTailModel.from_fits(self.decay, self.sweep)


def identify_clamped(run: IdentificationRun, with_sweep: bool = True) -> ClampedTail:
    """Free decay (after the sweep) and, if ``with_sweep``, the sweep's force-response fit of the free tail."""
    if run.clamped_tail == "none":
        raise ConfigError(f"{run.name}: no tail is clamped; a clamped-tail test holds one tail fixed")
    tail = run.kind.split("_", 1)[1]
    column = TAILS.index(tail)
    windows = measurement_windows(run.segments)
    if not windows:
        raise ConfigError(f"{run.name}: no sweep measure windows (the program has no amplitude-sweep steps)")
    t = np.asarray(run.t_s)
    start = max(w.end_s for w in windows) + DECAY_SKIP_SAMPLES / run.rig.sample_rate_hz
    after = t >= start - 1e-12
    if after.sum() < 100:
        raise ConfigError(f"{run.name}: no free decay after the sweep (the record ends at {t[-1]:.4g} s); the "
                          "clamped test needs a pluck and a quiet decay after its last sweep step")
    signal = run.strain_ue[after, column]
    decay = free_decay(t[after], signal, dominant_frequency_hz(t[after], signal), full_scale=run.full_scale_ue)
    if not with_sweep:
        return ClampedTail(tail, decay, None)
    points = sweep_points(t, run.strain_ue[:, column], run.base_accel_g, windows, full_scale_ue=run.full_scale_ue,
                          acquisition_filter=run.rig.acquisition_filter)
    sweep = fit_force_response(points, decay.natural_frequency_hz.value,
                               natural_frequency_std_hz=decay.natural_frequency_hz.std)
    return ClampedTail(tail, decay, sweep)


def identify_coupling(run: IdentificationRun, right: ClampedTailModel, left: ClampedTailModel) -> CouplingFit:
    """k from the coupled sweep, given both clamped-tail models."""
    windows = measurement_windows(run.segments)
    points = coupled_sweep_points(run.t_s, run.strain_ue, run.base_accel_g, windows, full_scale_ue=run.full_scale_ue,
                                  acquisition_filter=run.rig.acquisition_filter)
    try:
        return fit_coupling(points, right, left)
    except ConfigError as err:
        raise ConfigError(f"{run.name}: {err}") from None


# -- the whole identification -------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Identification:
    """Result of :func:`identify`.

    Attributes
    ----------
    parameters : the PlantParameters to write (identified values; the rest from ``base``)
    estimates : ``"right.natural_frequency_hz"``, ..., ``"coupling_per_s2"`` -> Estimate (identified only)
    sources : the same keys -> where each came from (a line for the file header and the report)
    clamped : tail -> ClampedTail
    coupling : the CouplingFit, if a coupled run was identified
    method : the method run
    runs : the names of the runs used
    """

    parameters: PlantParameters
    estimates: dict
    sources: dict
    clamped: dict
    coupling: CouplingFit | None
    method: str
    runs: tuple


def identify(runs: Iterable[IdentificationRun], method: str = "all",
             base: PlantParameters | None = None) -> Identification:
    """Identify the plant parameters from ``runs`` (module docstring); ``base`` supplies what is not identified."""
    runs = list(runs)
    check_kinds([(r.name, r.kind) for r in runs], method)
    by_kind = {r.kind: r for r in runs}
    base = base or load_plant_parameters()
    clamped = {t: identify_clamped(by_kind[f"clamped_{t}"], with_sweep=method != "free_decay") for t in TAILS}
    estimates: dict[str, Estimate] = {}
    sources: dict[str, str] = {}
    tails = {}
    coupling = None
    if method == "all":
        coupling = identify_coupling(by_kind["coupled"], clamped["right"].model, clamped["left"].model)
        k = coupling.coupling_per_s2.value
        estimates["coupling_per_s2"] = coupling.coupling_per_s2
        sources["coupling_per_s2"] = f"coupled sweep ({by_kind['coupled'].name}), full-ODE fit"
    else:
        k = base.coupling_per_s2
    for tail in TAILS:
        c = clamped[tail]
        decay_source = f"free decay of {by_kind[f'clamped_{tail}'].name}"
        values = dataclasses.asdict(base.tail(tail))
        clamped_hz = c.decay.natural_frequency_hz
        w2 = (2.0 * math.pi * clamped_hz.value) ** 2 - k
        if not w2 > 0.0:
            raise ConfigError(f"the {tail} tail's clamped frequency {clamped_hz.value:.6g} Hz and k = {k:.4g} 1/s^2 "
                              "leave no positive w^2")
        if coupling is not None:
            estimates[f"{tail}.natural_frequency_hz"] = coupling.natural_frequency_hz[tail]
            sources[f"{tail}.natural_frequency_hz"] = f"sqrt(W^2 - k), W from the {decay_source}"
        else:
            sources[f"{tail}.natural_frequency_hz"] = f"sqrt(W^2 - k), W from the {decay_source}, k from the base file"
            # w = sqrt(W^2 - k) with k fixed: dw/dW = W / w scales the interval about w.
            w_hz, gain = math.sqrt(w2) / (2.0 * math.pi), clamped_hz.value / (math.sqrt(w2) / (2.0 * math.pi))
            estimates[f"{tail}.natural_frequency_hz"] = Estimate(
                w_hz, gain * clamped_hz.std, w_hz - gain * (clamped_hz.value - clamped_hz.low),
                w_hz + gain * (clamped_hz.high - clamped_hz.value), clamped_hz.confidence)
        values["natural_frequency_hz"] = math.sqrt(w2) / (2.0 * math.pi)
        estimates[f"{tail}.linear_damping_per_s"] = c.decay.linear_damping_per_s
        sources[f"{tail}.linear_damping_per_s"] = decay_source
        if c.sweep is None:
            estimates[f"{tail}.quadratic_damping_per_ue"] = c.decay.quadratic_damping_per_ue
            sources[f"{tail}.quadratic_damping_per_ue"] = decay_source
        else:
            for name in ("quadratic_damping_per_ue", "cubic_stiffness_per_s2_ue2", "parametric_gain_per_s2_g"):
                estimates[f"{tail}.{name}"] = c.sweep.estimates[name]
                sources[f"{tail}.{name}"] = f"amplitude sweep of {by_kind[f'clamped_{tail}'].name}"
        for name in TAIL_FIELDS[1:]:
            if f"{tail}.{name}" in estimates:
                values[name] = estimates[f"{tail}.{name}"].value
        tails[tail] = values
    params = base.replace(right=tails["right"], left=tails["left"], coupling_per_s2=k)
    return Identification(params, estimates, sources, clamped, coupling, method, tuple(r.name for r in runs))


def identify_bags(paths: Sequence[str | os.PathLike], method: str = "all",
                  base: PlantParameters | None = None) -> tuple[Identification, list[IdentificationRun]]:
    """:func:`identify` on bags; returns the identification and the runs read.

    The bags' kinds are checked from their metadata before any bag's samples are read.
    """
    from tail_bags.reader import bag_info

    kinds = []
    for path in paths:
        name = f"bag {pathlib.Path(path)}"
        kinds.append((name, run_kind(recorded_rig_description(bag_info(path).metadata, name).clamped_tail)))
    check_kinds(kinds, method)
    runs = [IdentificationRun.from_bag(p) for p in paths]
    return identify(runs, method, base), runs


# -- output ------------------------------------------------------------------------------------------------
def report_rows(ident: Identification, true: PlantParameters | None = None) -> list[dict]:
    """One row per identified parameter: name, unit, identified Estimate, true value and relative error."""
    rows = []
    for key, estimate in ident.estimates.items():
        field = key.split(".")[-1]
        row = {"parameter": key, "unit": UNITS[field], "estimate": estimate, "source": ident.sources[key],
               "true": None, "error": None, "contains": None}
        if true is not None:
            value = true.coupling_per_s2 if key == "coupling_per_s2" else getattr(true.tail(key.split(".")[0]), field)
            row.update(true=value, error=estimate.value / value - 1.0 if value else None,
                       contains=estimate.contains(value))
        rows.append(row)
    return rows


def format_report(ident: Identification, true: PlantParameters | None = None) -> str:
    """The identification as a text table (parameter, true, identified +/- half the 95 % interval, error)."""
    lines = [f"{'parameter':<33} {'unit':<13} {'true':>12} {'identified':>12} {'+/- (95 %)':>11} {'error':>9}  "
             "in interval"]
    for row in report_rows(ident, true):
        e = row["estimate"]
        true_text = "-" if row["true"] is None else f"{row['true']:.6g}"
        error = "-" if row["error"] is None else f"{100 * row['error']:+.3f} %"
        inside = "-" if row["contains"] is None else ("yes" if row["contains"] else "NO")
        lines.append(f"{row['parameter']:<33} {row['unit']:<13} {true_text:>12} {e.value:>12.6g} "
                     f"{0.5 * (e.high - e.low):>11.3g} {error:>9}  {inside}")
    if ident.coupling is not None:
        modes = ", ".join(f"{m.value:.5g} Hz" for m in ident.coupling.coupled_mode_frequency_hz)
        clamped = ", ".join(f"{t} {ident.coupling.clamped_frequency_hz[t].value:.5g} Hz" for t in TAILS)
        lines.append(f"clamped frequencies W/2pi (free decays): {clamped}; coupled modes (both free): {modes}")
    return "\n".join(lines)


def write_parameter_file(path: str | os.PathLike, ident: Identification) -> None:
    """Write the identified parameters as a file the plant loads as is (``model_file``), atomically."""
    path = pathlib.Path(path)
    header = [f"Plant parameters identified ({ident.method}) from: {', '.join(ident.runs)}"]
    for key, estimate in ident.estimates.items():
        header.append(f"{key} = {estimate.value:.8g} [{estimate.low:.6g}, {estimate.high:.6g}] (95 %): "
                      f"{ident.sources[key]}")
    header.append("everything else (and k unless listed) from the base parameter file")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        write_plant_parameters(tmp, ident.parameters, header="\n".join(header))
        load_plant_parameters(tmp)  # what the plant will do with it
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # (mkstemp makes it private; an ordinary file is what is written)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


# -- does the identified model reproduce the measured response? -------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ResponseComparison:
    """The coupled sweep re-simulated with the identified parameters against the measured one.

    ``force_g`` (n,) per measure window, ``measured_ue`` and ``simulated_ue`` (n, 2) both tails'
    amplitudes at Omega / 2; ``worst_relative_error`` the largest |simulated / measured - 1| of the
    dominant tail of each window and of every tail above 10 % of the largest response.
    """

    force_g: np.ndarray
    measured_ue: np.ndarray
    simulated_ue: np.ndarray
    worst_relative_error: float


def reproduce_response(run: IdentificationRun, params: PlantParameters) -> ResponseComparison:
    """Run ``run``'s program on the rig simulator with ``params`` (same rig, start, noise seed) and compare."""
    if run.program is None:
        raise ConfigError(f"{run.name}: its excitation program is not recorded; cannot re-run it")
    if run.simulated_rig is None:
        raise ConfigError(f"{run.name}: not a simulated run (no simulator rig configuration recorded); the measured "
                          "curve can only be compared with the model through the response-curve tools")
    result = simulate(params, run.simulated_rig, run.program, float(run.t_s[-1]) + 1.0 / run.rig.sample_rate_hz)
    if result.fault is not None:
        raise ConfigError(f"{run.name} re-simulated with the identified parameters escaped: {result.fault}")
    windows = measurement_windows(run.segments)

    def amplitudes(t, strain, accel):
        pts = coupled_sweep_points(t, strain, accel, windows, acquisition_filter=run.rig.acquisition_filter)
        return np.array([p.force_g for p in pts]), np.abs(np.array([p.amplitude_ue for p in pts]))

    force, measured = amplitudes(run.t_s, run.strain_ue, run.base_accel_g)
    _, simulated = amplitudes(result.t_s, result.strain_ue, result.base_accel_g)
    relevant = measured > 0.1 * measured.max()
    error = np.abs(simulated / np.where(relevant, measured, 1.0) - 1.0)
    return ResponseComparison(force, measured, simulated, float(error[relevant].max()))
