"""What a parameter study measures at each point, one chunk of points at a time (ROS-free).

:func:`measure_chunk` is the task a study's chunk runs: it takes the validated
:class:`~tail_studies.spec.StudySpec` and a table of points and returns a table of
results. Two engines, chosen by the measures (they do not mix in one study):

**ODE** (the batch engine ``tail_model.integrator.integrate``, every point of a chunk that
shares a plant and a response frequency in one batch -- the fits' recording interval follows it --,
each point its own case -- law, gain, F -- and initial state):

* ``attractor_class`` -- the census's own settling and classification
  (:func:`tail_analysis.census.settle` and :meth:`~tail_analysis.census.SettledStates.labels`:
  integrated in ``simulation.chunk_s`` pieces until the fitted amplitudes agree to ``tolerance``):
  columns ``attractor_class`` (the census's kind, e.g. ``left-dominant, out of phase``),
  ``dissertation_type``, ``status``, ``right_amplitude_ue``, ``left_amplitude_ue``,
  ``phase_difference_deg``, ``settle_duration_s``. The initial state is used as given (no pluck).
* fixed-duration measures, from one run of ``run.settle_s + run.measure_s`` with the plucked tail's
  initial strain raised by ``run.pluck_ue`` (a tail at rest under parametric excitation stays at rest):

  - ``steady_amplitude``: amplitude at the response frequency over the measure window, per tail,
    the phase difference and relation, ``steady`` (the window's two halves agree to
    ``simulation.tolerance``), ``escaped``;
  - ``settling_time``: per tail, the end of the last two-period window whose fitted amplitude is
    more than ``run.settling_tolerance`` from the measure window's (0 if none; the controller
    tests' definition);
  - ``peak_voltage``: per tail, the largest |V| = |control force| / K_i over the measure window
    (the continuous law, unclipped), and ``within_authority`` (both peaks <= ``run.voltage_limit_v``);
  - ``mean_power``: per tail, the mean |P| over the measure window, P = C (V_k^2 - V_k-1^2) / (2 h)
    (``tail_controllers.power``'s definition, C its default capacitance);
  - ``suppression``: per tail, the point's steady amplitude over the open-loop amplitude from the
    same plucked state and excitation (the open-loop twin runs in the same batch; NaN where the
    open-loop tail is at rest, below ``simulation.trivial_ue``), the open-loop amplitudes and
    ``open_loop_steady``.

  A trajectory that escapes is reported as ``escaped`` with NaN amplitudes: NaN here is a marked
  "not defined", never a number lost.

**Identification** (``identification_estimates``): per point (a plant and a noise seed) the
identification plan's three experiments (:func:`~tail_identification.plan.identification_plan`,
noise on, seeds seed, seed + 1, seed + 2) are simulated on the ROS-free rig
(:func:`tail_model.simulation.simulate`: the sensor chain is per sample, so this engine runs
point by point, not in a batch) and identified (:func:`~tail_identification.pipeline.identify`).
One row per point and parameter: ``parameter``, ``unit``, ``true``, ``estimate``, ``std``, ``low``,
``high``, ``contains`` (the 95 % interval holds the true value), ``z`` ((estimate - true) / std),
``status`` (``ok``, or the one-line reason the point could not be identified, e.g. an escape). The
plan's design (which needs a continuation, 2 s) is computed once per plant in a chunk: a seed only
changes the rig seeds.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from tail_analysis.census import _check_step, _coefficients, settle
from tail_analysis.closed_loop import CaseBatch
from tail_analysis.modulation import CASES, CaseConfig
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters
from tail_model.integrator import integrate
from tail_model.model import escape_limits_ue

__all__ = ["MEASURES", "ODE_MEASURES", "IDENTIFICATION_MEASURES", "engine_of", "check_design", "measure_chunk",
           "point_plant", "point_case", "open_loop_case"]

#: Measures of the batch engine.
ODE_MEASURES = ("attractor_class", "steady_amplitude", "settling_time", "peak_voltage", "mean_power", "suppression")
#: Measures of the identification pipeline.
IDENTIFICATION_MEASURES = ("identification_estimates",)
MEASURES = ODE_MEASURES + IDENTIFICATION_MEASURES
_FIXED = ("steady_amplitude", "settling_time", "peak_voltage", "mean_power", "suppression")


def engine_of(measures: tuple[str, ...]) -> str:
    """``'ode'`` or ``'identification'``; ConfigError if a study mixes them."""
    kinds = {"identification" if m in IDENTIFICATION_MEASURES else "ode" for m in measures}
    if len(kinds) > 1:
        raise ConfigError("study key measures mixes identification_estimates with ODE measures; accepted: "
                          f"any of {', '.join(ODE_MEASURES)}, or identification_estimates alone")
    return kinds.pop()


def _row_value(row: Any, name: str, default: Any) -> Any:
    return row[name] if name in row and not (isinstance(row[name], float) and math.isnan(row[name])) else default


def point_plant(spec, row: Any, cache: dict | None = None) -> PlantParameters:
    """The PlantParameters of one design point (its variant, then its ``plant.<field>`` values)."""
    from .plants import _apply

    variant = str(_row_value(row, "plant", spec.plants[0][0]))
    values = tuple((k[6:], float(row[k])) for k in row.keys() if k.startswith("plant."))
    key = (variant, values)
    if cache is not None and key in cache:
        return cache[key]
    params = _apply(spec.plant(variant), {}, dict(values))
    if cache is not None:
        cache[key] = params
    return params


def point_case(spec, row: Any) -> CaseConfig:
    """The CaseConfig of one design point (the study's case with the point's axis values)."""
    changes = {k: (str(row[k]) if k == "case" else float(row[k])) for k in
               ("case", "amplitude_g", "frequency_hz", "gain", "absorber_damping_ratio", "absorber_offset_rad_s")
               if k in row.keys()}
    return spec.case.replace(**changes) if changes else spec.case


def open_loop_case(case: CaseConfig) -> CaseConfig:
    """The same excitation without control (the suppression reference)."""
    excitation = case.excitation
    return case.replace(case=next(n for n, (e, law) in CASES.items() if e == excitation and law == "none"), gain=0.0)


def _initial(spec, row: Any) -> np.ndarray:
    """(u1, v1, u2, v2) of one design point: the study's initial state with the point's axis values."""
    (s1, s2), (v1, v2) = spec.initial_strain_ue, spec.initial_velocity_ue_per_s
    return np.array([float(_row_value(row, name, default)) for name, default in (
        ("right_strain_ue", s1), ("right_velocity_ue_per_s", v1), ("left_strain_ue", s2),
        ("left_velocity_ue_per_s", v2))])


def check_design(spec, points) -> None:
    """Validate every distinct plant and case of the design up front (one-line ConfigError naming the point)."""
    plant_cols = [c for c in points.columns if c == "plant" or c.startswith("plant.")]
    case_cols = [c for c in points.columns if c in ("case", "amplitude_g", "frequency_hz", "gain",
                                                    "absorber_damping_ratio", "absorber_offset_rad_s")]
    cache: dict = {}
    for _, row in points.drop_duplicates(plant_cols).iterrows() if plant_cols else [(0, points.iloc[0])]:
        try:
            plant = point_plant(spec, row, cache)
        except ConfigError as err:
            raise ConfigError(f"design point {int(row['point_id'])}: {err}") from None
        if spec.engine == "ode":
            for _, crow in (points.drop_duplicates(case_cols).iterrows() if case_cols else [(0, row)]):
                try:
                    case = point_case(spec, crow)
                    _check_step(plant, spec.simulation, [case])
                except ConfigError as err:
                    raise ConfigError(f"design point {int(crow['point_id'])}: {err}") from None


def measure_chunk(spec, points):
    """Run the study's measures on ``points`` (a DataFrame slice of the design); returns the result table."""
    import pandas as pd

    if spec.engine == "identification":
        return _identification_chunk(spec, points)
    cache: dict = {}
    plant_cols = [c for c in points.columns if c == "plant" or c.startswith("plant.")]
    cases_all = {i: point_case(spec, row) for i, row in points.iterrows()}
    # One batch per plant and recording rate: the fits' sampling interval follows the batch's highest
    # response frequency, so points are batched only with points of the same one (a point's result then
    # never depends on which other points share its chunk).
    keys = points[plant_cols].astype(str).agg("|".join, axis=1) if plant_cols else pd.Series("", index=points.index)
    keys = keys + "|" + pd.Series({i: f"{_recording_frequency_rad_s(c):.12g}" for i, c in cases_all.items()})
    parts = []
    for _, group in points.groupby(keys, sort=False):
        plant = point_plant(spec, group.iloc[0], cache)
        cases = [cases_all[i] for i in group.index]
        states = np.array([_initial(spec, row) for _, row in group.iterrows()])
        columns: dict[str, Any] = {"point_id": group["point_id"].to_numpy()}
        if "attractor_class" in spec.measures:
            columns.update(_attractor_columns(plant, cases, states, spec))
        if any(m in spec.measures for m in _FIXED):
            columns.update(_fixed_columns(plant, cases, states, spec))
        parts.append(pd.DataFrame(columns))
    return pd.concat(parts, ignore_index=True).sort_values("point_id", kind="stable").reset_index(drop=True)


def _recording_frequency_rad_s(case: CaseConfig) -> float:
    """The highest response frequency of a batch of this case alone (``CaseBatch.response_frequencies_rad_s``)."""
    omega = 2.0 * math.pi * case.frequency_hz
    return omega if case.excitation == "primary" or case.control == "ppf" else 0.5 * omega


# -- ODE: the census's classification ----------------------------------------------------------------
def _attractor_columns(plant, cases, states, spec) -> dict:
    settled = settle(plant, cases, states, spec.simulation)
    kinds, types = settled.labels(spec.simulation)
    amps = settled.amplitudes_ue.copy()
    undefined = np.isin(settled.status, ("escaped", "unsettled"))
    amps[undefined] = np.nan
    return {"attractor_class": kinds.astype(str), "dissertation_type": types.astype(str),
            "status": settled.status.astype(str), "right_amplitude_ue": amps[:, 0], "left_amplitude_ue": amps[:, 1],
            "phase_difference_deg": np.where(undefined, np.nan, np.degrees(settled.phase_difference_rad)),
            "settle_duration_s": settled.duration_s}


# -- ODE: fixed-duration runs ------------------------------------------------------------------------------
@dataclasses.dataclass
class _Run:
    t_coarse: np.ndarray          # (k,) the whole run, ~samples_per_period per response period
    coarse: np.ndarray            # (k, rows, n)
    t_fine: np.ndarray            # (m,) the measure window, every step
    fine: np.ndarray              # (m, rows, n)
    escaped: np.ndarray           # (n,)
    batch: CaseBatch


def _integrate_fixed(plant, cases, states, spec) -> _Run:
    st, run = spec.simulation, spec.run
    h = st.step_s
    _check_step(plant, st, cases)
    batch = CaseBatch(plant, cases)
    coefficients = _coefficients(plant, cases)
    limits = escape_limits_ue(plant, st.escape_margin)
    omega = float(max(batch.response_frequencies_rad_s()[0].max(), batch.response_frequencies_rad_s()[1].max()))
    every = max(1, int(2 * math.pi / omega / st.samples_per_period / h))
    n_settle = int(round(run.settle_s / h / every)) * every
    n_measure = int(round(run.measure_s / h))
    y0 = np.vstack([states.T, batch.initial_controller_states()])
    kw = dict(escape_limits_ue=limits, feedback=batch.feedback)
    first = integrate(coefficients, tuple(y0), 0.0, n_settle * h, h, batch.forcing, record_every=every, **kw)
    second = integrate(coefficients, tuple(np.asarray(first.final_state)), n_settle * h, n_measure * h, h,
                       batch.forcing, record_every=1, **kw)
    escaped = np.asarray(first.escaped) | np.asarray(second.escaped)
    t_coarse = np.concatenate([first.t_s, second.t_s[every::every]])
    coarse = np.concatenate([first.state, second.state[every::every]])
    return _Run(t_coarse, coarse, second.t_s, second.state, escaped, batch)


def _harmonic(t: np.ndarray, x: np.ndarray, w: float) -> np.ndarray:
    """(c, s, offset) (3, n) of x (m, n) ~ c cos(w t) + s sin(w t) + offset, least squares, column by column.

    The projection is accumulated sample by sample, the same additions in the same order for every
    column, so a point's fit never depends on which other points share its batch (LAPACK's
    multi-column lstsq and BLAS products do not promise that: their results change in the last bits
    with the number of columns).
    """
    projection = np.linalg.pinv(np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)]))  # (3, m)
    out = np.zeros((3, x.shape[1]))
    for k in range(x.shape[0]):
        out += projection[:, k:k + 1] * x[k]
    return out


def _fit_amplitudes(t: np.ndarray, x: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Least-squares amplitude at omega (n,) of every column of x (m, n) over the samples t (m,)."""
    out = np.empty(x.shape[1])
    for w in np.unique(omega):
        cols = np.flatnonzero(omega == w)
        coef = _harmonic(t, x[:, cols], w)
        out[cols] = np.hypot(coef[0], coef[1])
    return out


def _phase_difference_deg(t: np.ndarray, x1: np.ndarray, x2: np.ndarray, omega: np.ndarray) -> np.ndarray:
    out = np.empty(x1.shape[1])
    for w in np.unique(omega):
        cols = np.flatnonzero(omega == w)
        c1, c2 = _harmonic(t, x1[:, cols], w), _harmonic(t, x2[:, cols], w)
        # c cos + s sin = A cos(wt + phi): phi = atan2(-s, c) (response.harmonic_fit)
        d = np.arctan2(-c2[1], c2[0]) - np.arctan2(-c1[1], c1[0])
        out[cols] = np.degrees(np.angle(np.exp(1j * d)))
    return out


def _settling_times(t: np.ndarray, x: np.ndarray, omega: np.ndarray, final: np.ndarray, tolerance: float,
                    floor_ue: float) -> np.ndarray:
    """End of the last two-period window whose amplitude is outside final +/- tolerance (0 if none)."""
    out = np.zeros(x.shape[1])
    for w in np.unique(omega):
        cols = np.flatnonzero(omega == w)
        period = 2 * math.pi / w
        ends = np.arange(t[0] + 2 * period, t[-1] + 1e-9, 0.25 * period)
        amps = np.empty((len(ends), len(cols)))
        for k, e in enumerate(ends):
            mask = (t >= e - 2 * period) & (t <= e)
            amps[k] = _fit_amplitudes(t[mask], x[mask][:, cols], np.full(len(cols), w))
        band = tolerance * np.maximum(final[cols], floor_ue)
        outside = np.abs(amps - final[cols]) > band
        last = np.where(outside.any(axis=0), len(ends) - 1 - np.argmax(outside[::-1], axis=0), -1)
        out[cols] = np.where(last >= 0, ends[np.maximum(last, 0)], 0.0)
    return out


def _voltages(run: _Run, plant: PlantParameters) -> np.ndarray:
    """(m, 2, n) actuator voltage over the measure window (0 without feedback)."""
    fine, feedback = run.fine, run.batch.feedback
    if feedback is None:
        return np.zeros((fine.shape[0], 2, fine.shape[2]))
    gain = np.array([[plant.tail(t).actuator_gain_ue_per_s2_v] for t in TAILS])
    out = np.empty((fine.shape[0], 2, fine.shape[2]))
    for k in range(fine.shape[0]):
        force, _ = feedback.evaluate(fine[k, [0, 2]], fine[k, [1, 3]], fine[k, 4:])
        out[k] = force / gain
    return out


def _fixed_columns(plant, cases, states, spec) -> dict:
    from tail_controllers.settings import PowerSettings

    st, run = spec.simulation, spec.run
    plucked = states.copy()
    plucked[:, 0 if run.pluck_tail == "right" else 2] += run.pluck_ue
    want_open = "suppression" in spec.measures
    n = len(cases)
    all_cases = list(cases) + ([open_loop_case(c) for c in cases] if want_open else [])
    all_states = np.vstack([plucked, plucked]) if want_open else plucked
    r = _integrate_fixed(plant, all_cases, all_states, spec)
    omega = r.batch.response_frequencies_rad_s()[0]
    half = len(r.t_fine) // 2
    amps, first_half, second_half = (np.stack([_fit_amplitudes(t_, x_[:, row], omega) for row in (0, 2)]) for t_, x_ in
                                     ((r.t_fine, r.fine), (r.t_fine[:half], r.fine[:half]),
                                      (r.t_fine[half:], r.fine[half:])))
    steady = (np.abs(second_half - first_half) <= st.tolerance * np.maximum(second_half, st.trivial_ue)).all(axis=0)
    escaped = r.escaped
    amps = np.where(escaped, np.nan, amps)
    dphi = _phase_difference_deg(r.t_fine, r.fine[:, 0], r.fine[:, 2], omega)
    out: dict[str, Any] = {}
    sel = slice(0, n)
    if any(m in spec.measures for m in ("steady_amplitude", "suppression")):
        relation = np.where(np.abs(dphi) <= 90.0, "in phase", "out of phase")
        relation = np.where((amps < st.trivial_ue).any(axis=0), "", relation)
        out.update({"right_amplitude_ue": amps[0, sel], "left_amplitude_ue": amps[1, sel],
                    "phase_difference_deg": np.where(escaped, np.nan, dphi)[sel], "phase_relation": relation[sel],
                    "steady": steady[sel], "escaped": escaped[sel]})
    if "settling_time" in spec.measures:
        for i, tail in enumerate(TAILS):
            final = amps[i, sel]
            times = _settling_times(r.t_coarse, r.coarse[:, 2 * i, sel], omega[sel], np.nan_to_num(final),
                                    run.settling_tolerance, st.trivial_ue)
            out[f"{tail}_settling_time_s"] = np.where(escaped[sel], np.nan, times)
    if any(m in spec.measures for m in ("peak_voltage", "mean_power")):
        volts = _voltages(r, plant)[:, :, sel]
        if "peak_voltage" in spec.measures:
            peak = np.abs(volts).max(axis=0)
            for i, tail in enumerate(TAILS):
                out[f"{tail}_peak_voltage_v"] = peak[i]
            out["within_authority"] = (peak <= run.voltage_limit_v).all(axis=0)
        if "mean_power" in spec.measures:
            capacitance = PowerSettings().capacitance_f
            power = capacitance * np.diff(volts * volts, axis=0) / (2.0 * st.step_s)
            mean = np.abs(power).mean(axis=0)
            for i, tail in enumerate(TAILS):
                out[f"{tail}_mean_power_w"] = mean[i]
    if want_open:
        open_amps = amps[:, n:]
        for i, tail in enumerate(TAILS):
            out[f"{tail}_open_loop_amplitude_ue"] = open_amps[i]
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = amps[i, sel] / open_amps[i]
            out[f"{tail}_suppression"] = np.where(open_amps[i] >= st.trivial_ue, ratio, np.nan)
        out["open_loop_steady"] = steady[n:]
    return out


# -- identification -------------------------------------------------------------------------------------
def _identification_chunk(spec, points):
    import pandas as pd

    from tail_identification.pipeline import UNITS, IdentificationRun, identify, report_rows
    from tail_identification.plan import identification_plan
    from tail_model.rig import RigConfig, describe
    from tail_model.simulation import simulate

    plans: dict = {}
    cache: dict = {}
    rows = []
    for _, point in points.iterrows():
        plant = point_plant(spec, point, cache)
        key = id(plant)
        seed = int(_row_value(point, "seed", spec.identification.seed))
        status, report = "ok", []
        try:
            if key not in plans:
                plans[key] = identification_plan(plant, dataclasses.replace(spec.identification, seed=0))
            runs = []
            for offset, experiment in enumerate(plans[key]):
                rig = RigConfig(**{k.split(".", 1)[1]: tuple(v) if isinstance(v, list) else v
                                   for k, v in experiment.rig.items()})
                rig = dataclasses.replace(rig, seed=seed + offset)
                result = simulate(plant, rig, experiment.program, experiment.duration_s)
                if result.fault is not None:
                    raise ConfigError(f"{experiment.name} escaped: {result.fault}")
                runs.append(IdentificationRun.from_record(experiment.name, result, experiment.program,
                                                          describe(rig, f"study {experiment.name}"), plant, rig))
            report = report_rows(identify(runs, base=plant), plant)
        except ConfigError as err:
            status = str(err).splitlines()[0]
        if not report:
            rows.append({"point_id": int(point["point_id"]), "parameter": "", "unit": "", "true": math.nan,
                         "estimate": math.nan, "std": math.nan, "low": math.nan, "high": math.nan, "contains": False,
                         "z": math.nan, "status": status})
        for r in report:
            e = r["estimate"]
            rows.append({"point_id": int(point["point_id"]), "parameter": r["parameter"],
                         "unit": UNITS[r["parameter"].split(".")[-1]], "true": float(r["true"]),
                         "estimate": e.value, "std": e.std, "low": e.low, "high": e.high,
                         "contains": bool(r["contains"]), "z": (e.value - r["true"]) / e.std if e.std > 0 else math.nan,
                         "status": status})
    return pd.DataFrame(rows)
