"""main_job: a real experiment on the simulated rig, end to end, through the node graph.

Principal parametric resonance (ch. 2): the shaker drives the base at about
3 g near 18 Hz, both tails start at rest and the right tail is plucked
slightly. The run continues until both tails' response at half the excitation
frequency has settled, then the job prints the steady amplitudes and the
phase relation of the tails and writes the strain time series (CSV, NPZ), a
plot (PNG) and a summary (JSON) to the output folder.

Then the same experiment runs again with cubic velocity feedback on both
tails (ch. 3; gain ``--cubic-gain-s-per-ue2``, the controllers' calibrated
default): the job reports the closed loop's steady amplitudes, the reduction
against the open loop, each PZT's peak voltage and mean power (mean |P| of
P = V C dV/dt over the steady window: a capacitor's plain mean power is ~0),
writes ``closed_loop_strain.csv`` / ``.npz`` (strain and the commanded
voltages) and plots both runs in ``comparison.png``. ``--open-loop-only``
skips it.

Every run is recorded as a rosbag2 bag (MCAP) under ``--bag-dir`` (default
``bags/``, one bag per run, with the full parameter set of every node), and
the report is built from the bags read back with
:func:`~tail_bags.reader.read_bag`.

API: :class:`MainJobSpec` (every option, checked) and :func:`run_main_job`,
which returns the summary it writes to ``summary.json``; the command
(:mod:`tail_bringup.cli.main_job`) parses the command line into a spec and
prints the summary.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import time

import numpy as np

from tail_bags.reader import read_bag
from tail_common.access_policy import ENCLAVES
from tail_common.config import param, validate
from tail_common.errors import ConfigError
from tail_common.files import check_output_dir
from tail_common.parameters import TAILS
from tail_common.ros.collector import SampleCollector
from tail_common.run_record import RunRecord
from tail_common.signal_fits import (
    dominant_frequency_hz,
    harmonic_fit,
    phase_difference_rad,
    phase_relation,
    steady_state,
)
from tail_controllers.power import instantaneous_power_w
from tail_controllers.settings import NEURAL_REFERENCES, CubicVelocitySettings, PowerSettings
from tail_excitation.generator_settings import GeneratorSettings
from tail_excitation.programs import ExcitationProgram, PluckEvent, SineStep, write_program
from tail_model.rig import RigConfig

from .emulated_rig import through_emulator
from .graph_spec import ControllerSpec, GraphSpec, PlantSpec
from .main_job_identification import run_identification
from .run_output import watched_run
from .neural_comparison import run_neural_comparison
from .realtime_report import closed_loop_verdict, realtime_account
from .recorded_run import Recording, record_run

__all__ = ["MainJobSpec", "run_main_job", "parametric_resonance_program"]

#: Window over which amplitudes are compared for steady state, rig seconds.
STEADY_WINDOW_S = 2.0
#: Relative change of amplitude between consecutive windows that counts as settled.
STEADY_TOLERANCE = 0.005
#: Below this amplitude (ue) a tail counts as at rest (the trivial response).
TRIVIAL_UE = 1.0


def parametric_resonance_program(amplitude_g: float, frequency_hz: float, pluck_tail: str,
                                 pluck_ue: float, pluck_at_s: float) -> ExcitationProgram:
    """Shaker sine until stopped, with one pluck."""
    return ExcitationProgram(output="shaker", steps=(SineStep(amplitude_g, frequency_hz, 0.0, 0.0),),
                             events=(PluckEvent(pluck_at_s, pluck_tail, pluck_ue),))


@dataclasses.dataclass(frozen=True)
class MainJobSpec:
    """Everything the main job does, checked once (the command's options, one field each)."""

    output_dir: str = param("out/main_job", description="folder for the time series, plots and summary")
    bag_dir: str = param("bags", description="folder the runs are recorded into (one bag per run)")
    amplitude_g: float = param(3.0, description="shaker amplitude", unit="g", ge=0.0, le=10.0)
    frequency_hz: float = param(18.0, description="shaker frequency", unit="Hz", gt=0.0, le=200.0)
    pluck_tail: str = param("right", description="tail plucked at the start", choices=TAILS)
    pluck_ue: float = param(5.0, description="pluck release strain", unit="ue", ge=-300.0, le=300.0)
    pluck_at_s: float = param(0.5, description="pluck time", unit="s", ge=0.0)
    min_duration_s: float = param(10.0, description="run at least this long", unit="s", gt=0.0)
    max_duration_s: float = param(120.0, description="give up settling after this", unit="s", gt=0.0, le=3600.0)
    seed: int = param(0, description="measurement-noise seed", ge=0)
    processes: bool = param(False, description="run each node in its own process")
    cubic_gain_s_per_ue2: float = param(CubicVelocitySettings().gain_s_per_ue2, description="cubic velocity "
                                        "feedback gain G of the closed-loop run (force -G u'^3)", unit="s/ue^2",
                                        ge=0.0)
    open_loop_only: bool = param(False, description="skip the closed-loop run")
    skip_identification: bool = param(False, description="skip the identification experiments and report")
    neural: bool = param(False, description="instead: open loop, cubic feedback and the neurocontroller at 1 kHz")
    neural_reference: str = param("zero", description="reference model of the neurocontroller in the neural mode",
                                  choices=NEURAL_REFERENCES)
    domain_id: int = param(-1, description="ROS domain id; -1 = the environment's ROS_DOMAIN_ID", ge=-1, le=232)
    keystore: str = param("", description="DDS-Security keystore (tail_keystore create DIR): every node in its own "
                          "process and its enclave, Enforce mode (implies processes); empty = security off")
    sample_rate_hz: float = param(RigConfig().sample_rate_hz, description="the rig's sample rate of the open- and "
                                  "closed-loop runs (the controllers' too; the dissertation's rig: 2 kHz, section "
                                  "5.5); through the bridge also the emulated target's sample clock",
                                  unit="Hz", ge=100.0, le=20000.0)
    rig: str = param("sim", description="sim: the lockstep plant simulator; emulator: the rig bridge and the emulated "
                     "target in real time (implies processes; the identification experiments too)",
                     choices=("sim", "emulator"))

    def __post_init__(self) -> None:
        validate(self)
        if self.rig != "sim":
            if self.neural:
                raise ConfigError(f"--rig {self.rig} does not run --neural yet (the neurocontroller comparison runs "
                                  "on the lockstep simulator); use --rig sim")
            object.__setattr__(self, "processes", True)  # (the bridge and its target are processes)
        if self.keystore:
            object.__setattr__(self, "processes", True)  # (an in-process graph is one participant, one identity)
        if not self.min_duration_s <= self.max_duration_s:
            raise ConfigError(f"min_duration_s = {self.min_duration_s:g} must be <= max_duration_s = "
                              f"{self.max_duration_s:g}")

    @property
    def security(self):
        """The runs' :class:`tail_security.bringup.Security` (None: security off)."""
        if not self.keystore:
            return None
        from tail_security.bringup import Security

        return Security(pathlib.Path(self.keystore))

    @property
    def ros_domain_id(self) -> int | None:
        """The domain to run on (None: the environment's)."""
        return None if self.domain_id < 0 else self.domain_id


def run_main_job(spec: MainJobSpec) -> dict:
    """Run the experiment open loop, then closed loop; returns the summary also written to summary.json."""
    out = check_output_dir(spec.output_dir, "output directory (--output-dir)")
    check_output_dir(spec.bag_dir, "bag directory (--bag-dir)")
    if spec.security is not None:  # (before any work: the keystore, every enclave, the middleware's plugins)
        spec.security.check(ENCLAVES)
    out.mkdir(parents=True, exist_ok=True)
    program = parametric_resonance_program(spec.amplitude_g, spec.frequency_hz, spec.pluck_tail,
                                           spec.pluck_ue, spec.pluck_at_s)
    program_file = out / "excitation_program.yaml"
    write_program(program_file, program)
    if spec.neural:
        return run_neural_comparison(spec, program_file)
    response_hz = 0.5 * spec.frequency_hz  # principal parametric resonance responds at W/2
    record, fault, wall_s, bag, bridge = _run_graph(spec, out, program_file, ControllerSpec({"law": "zero"}),
                                                    response_hz, "logs", "open_loop")
    summary = _report(spec, out, record, response_hz, wall_s, fault, settled_flag=_final_settled(record, response_hz))
    summary["bag"] = str(bag)
    if bridge is not None:
        summary["realtime"] = realtime_account(bridge)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if not spec.open_loop_only and not fault:
        cubic = ControllerSpec({"law": "cubic_velocity", "cubic_velocity.gain_s_per_ue2": spec.cubic_gain_s_per_ue2})
        closed, closed_fault, closed_wall, closed_bag, closed_bridge = _run_graph(
            spec, out, program_file, cubic, response_hz, "logs_closed_loop", "cubic_feedback")
        summary["closed_loop"] = _closed_loop_report(spec, out, summary, record, closed, response_hz, closed_wall,
                                                     closed_fault)
        summary["closed_loop"]["bag"] = str(closed_bag)
        if closed_bridge is not None:
            summary["closed_loop"]["realtime"] = realtime_account(closed_bridge)
            summary["closed_loop"]["realtime_invalid"] = closed_loop_verdict(summary["closed_loop"]["realtime"],
                                                                             spec.sample_rate_hz)
        summary["fault"] = summary["fault"] or closed_fault
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if not spec.skip_identification and not summary["fault"]:
        summary["identification"] = run_identification(spec, out)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _run_graph(spec: MainJobSpec, out: pathlib.Path, program_file: pathlib.Path, controller: ControllerSpec,
               response_hz: float, log_folder: str, run_name: str):
    """One run through the node graph, recorded into a bag under ``bag_dir``, until both tails settle.

    Returns (record read back from the bag, fault or None, wall s, bag path, the bridge's last diagnostics
    values or None).
    """
    graph = GraphSpec(PlantSpec.from_parameters({"rig.seed": spec.seed, "rig.sample_rate_hz": spec.sample_rate_hz}),
                      GeneratorSettings(program_file=str(program_file)), {t: controller for t in TAILS})
    if spec.rig == "emulator":  # (the run's rig facts -- rate, seed -- to the bridge's calibration and the target)
        graph = through_emulator(graph, out / log_folder)

    live = SettledEnd(response_hz, spec.min_duration_s)

    def check(collector: SampleCollector) -> bool:  # (stops the run once the cut below exists in the record)
        if collector.latest_ns * 1e-9 < live.next_s:
            return False
        return live.update(collector.record()) is not None

    bag_path = pathlib.Path(spec.bag_dir) / f"main_job_{run_name}_{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"
    with watched_run(run_name.replace("_", " "), out / log_folder, spec.max_duration_s, at_most=True) as progress:
        run = record_run(graph, Recording(bag_path, spec.max_duration_s, processes=spec.processes, collect=True,
                                          log_dir=out / log_folder, security=spec.security),
                         domain_id=spec.ros_domain_id, stop=check, progress=progress)
    # The report is built from the bag, not from the live collector: what was recorded is what is reported,
    # cut where the response had settled -- the same rig time whatever the machine's load made the live
    # collector see, and so the same figures.
    record = _without_commands_in_flight(read_bag(bag_path))
    end_s = SettledEnd(response_hz, spec.min_duration_s).update(record)
    return (record if end_s is None else _before(record, end_s)), run.fault, run.wall_s, bag_path, run.bridge


class SettledEnd:
    """The rig time at which a run is cut: the first ``k * STEADY_WINDOW_S`` at which it has settled.

    Candidates start at ``max(min_duration_s, 3 windows)`` and follow on a grid of one window; at each,
    both tails' response over the samples before it must have settled (:func:`_final_settled`). The cut
    depends on the samples only, so a run reports the same figures however late the live collector
    noticed (on a loaded machine, seconds of rig time later).
    """

    def __init__(self, response_hz: float, min_duration_s: float):
        self.response_hz = response_hz
        self.next_s = STEADY_WINDOW_S * math.ceil(max(min_duration_s, 3 * STEADY_WINDOW_S) / STEADY_WINDOW_S - 1e-9)
        self.end_s: float | None = None

    def update(self, record: RunRecord) -> float | None:
        """Check every candidate the record reaches; the cut, once one has settled (None until then)."""
        last_s = float(record.t_s[-1]) if len(record.t_ns) else 0.0
        while self.end_s is None and self.next_s <= last_s + 1e-9:
            if _final_settled(_before(record, self.next_s), self.response_hz):
                self.end_s = self.next_s
            else:
                self.next_s += STEADY_WINDOW_S
        return self.end_s


def _before(record: RunRecord, end_s: float) -> RunRecord:
    """The record's samples before rig time ``end_s``."""
    keep = record.t_ns < round(end_s * 1e9)
    return RunRecord(*(getattr(record, f.name)[keep] for f in dataclasses.fields(RunRecord)))


def _without_commands_in_flight(record: RunRecord) -> RunRecord:
    """The record without its last samples whose commands had not arrived when it was taken."""
    answered = ~np.isnan(record.voltage_v).any(axis=1)
    n = len(answered) - int(np.argmax(answered[::-1])) if answered.any() else 0
    return RunRecord(*(getattr(record, f.name)[:n] for f in dataclasses.fields(RunRecord)))


def _final_settled(record, response_hz: float) -> bool:
    return all(
        steady_state(record.t_s, record.strain_ue[:, i], response_hz, window_s=STEADY_WINDOW_S,
                     tolerance=STEADY_TOLERANCE, floor=TRIVIAL_UE).settled
        for i in range(2)
    )


def _report(spec, out: pathlib.Path, record, response_hz: float, wall_s: float, fault, settled_flag: bool) -> dict:
    t = record.t_s
    if len(t) < 100:
        raise RuntimeError("the rig produced fewer than 100 samples; see the node logs")
    last = t > t[-1] - 2.0 * STEADY_WINDOW_S
    fits = {tail: harmonic_fit(t[last], record.strain_ue[last, i], response_hz) for i, tail in enumerate(TAILS)}
    dphi = phase_difference_rad(fits["right"], fits["left"])
    trivial = all(f.amplitude < TRIVIAL_UE for f in fits.values())
    summary = {
        "experiment": "principal parametric resonance",
        "base_accel_amplitude_g": spec.amplitude_g,
        "excitation_frequency_hz": spec.frequency_hz,
        "response_frequency_hz": response_hz,
        "pluck": {"tail": spec.pluck_tail, "strain_ue": spec.pluck_ue, "at_s": spec.pluck_at_s},
        "settled": settled_flag,
        "rig_time_s": float(t[-1]),
        "samples": int(len(t)),
        "sample_rate_hz": spec.sample_rate_hz,
        "wall_time_s": wall_s,
        "real_time_factor": float(t[-1] / wall_s),
        "steady_amplitude_ue": {tail: f.amplitude for tail, f in fits.items()},
        "dominant_frequency_hz": {tail: dominant_frequency_hz(t[last], record.strain_ue[last, i])
                                  for i, tail in enumerate(TAILS)},
        "phase_left_minus_right_deg": math.degrees(dphi),
        "phase_relation": "trivial (both at rest)" if trivial else phase_relation(dphi),
        "fault": fault,
        "mode": "processes" if spec.processes else "in-process",
        "rig": spec.rig,
    }
    data = np.column_stack([t, record.strain_ue, record.base_accel_g])
    np.savetxt(out / "strain.csv", data, delimiter=",", fmt="%.9g",
               header="t_s,right_strain_ue,left_strain_ue,base_accel_g", comments="")
    np.savez_compressed(out / "strain.npz", t_s=t, strain_ue=record.strain_ue, base_accel_g=record.base_accel_g)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _plot(out / "strain.png", t, record.strain_ue, summary)
    return summary


def _closed_loop_report(spec, out: pathlib.Path, summary: dict, open_record, record, response_hz: float,
                        wall_s: float, fault) -> dict:
    """Steady amplitudes, reduction, peak voltage and mean power of the closed-loop run; writes its files."""
    t = record.t_s
    if len(t) < 100:
        raise RuntimeError("the closed-loop rig produced fewer than 100 samples; see the node logs")
    last = t > t[-1] - 2.0 * STEADY_WINDOW_S
    capacitance = PowerSettings().capacitance_f
    steady = {}
    voltage, power = {}, {}
    for i, tail in enumerate(TAILS):
        steady[tail] = harmonic_fit(t[last], record.strain_ue[last, i], response_hz).amplitude
        v = record.voltage_v[:, i]
        answered = ~np.isnan(v)  # in --processes mode a collector may miss a command
        voltage[tail] = float(np.max(np.abs(v[answered]))) if answered.any() else math.nan
        p = instantaneous_power_w(t, np.where(answered, v, 0.0), capacitance)
        both = answered & np.concatenate([[False], answered[:-1]]) & last
        power[tail] = float(np.mean(np.abs(p[both]))) if both.any() else math.nan
    open_amplitude = summary["steady_amplitude_ue"]
    closed = {
        "law": "cubic_velocity",
        "cubic_gain_s_per_ue2": spec.cubic_gain_s_per_ue2,
        "settled": _final_settled(record, response_hz),
        "rig_time_s": float(t[-1]),
        "samples": int(len(t)),
        "wall_time_s": wall_s,
        "steady_amplitude_ue": steady,
        "reduction_percent": {tail: 100.0 * (1.0 - steady[tail] / open_amplitude[tail]) for tail in TAILS},
        "peak_voltage_v": voltage,
        "mean_power_w": power,
        "pzt_capacitance_f": capacitance,
        "fault": fault,
    }
    np.savetxt(out / "closed_loop_strain.csv", np.column_stack([t, record.strain_ue, record.base_accel_g,
                                                                record.voltage_v]),
               delimiter=",", fmt="%.9g", comments="",
               header="t_s,right_strain_ue,left_strain_ue,base_accel_g,right_voltage_v,left_voltage_v")
    np.savez_compressed(out / "closed_loop_strain.npz", t_s=t, strain_ue=record.strain_ue,
                        base_accel_g=record.base_accel_g, voltage_v=record.voltage_v)
    _plot_comparison(out / "comparison.png", open_record, record, summary, closed)
    return closed


def _plot_comparison(path: pathlib.Path, open_record, closed_record, summary: dict, closed: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 9), constrained_layout=True)
    for ax, i, tail in ((axes[0], 0, "right"), (axes[1], 1, "left")):
        ax.plot(open_record.t_s, open_record.strain_ue[:, i], lw=0.4, color="0.6", label="open loop")
        ax.plot(closed_record.t_s, closed_record.strain_ue[:, i], lw=0.4, color="C0" if i == 0 else "C1",
                label="cubic velocity feedback")
        ax.set_ylabel(f"{tail} tail strain (ue)")
        ax.set_title(f"{tail} tail: {summary['steady_amplitude_ue'][tail]:.1f} ue open loop, "
                     f"{closed['steady_amplitude_ue'][tail]:.1f} ue closed loop "
                     f"({closed['reduction_percent'][tail]:.1f} % less)", fontsize=10)
        ax.legend(loc="upper right")
    axes[1].set_xlabel("time (s)")
    for i, tail in enumerate(TAILS):
        axes[2].plot(closed_record.t_s, closed_record.voltage_v[:, i], lw=0.4, label=f"{tail} PZT",
                     color="C0" if i == 0 else "C1")
    axes[2].set_xlabel("time (s)")
    axes[2].set_ylabel("PZT voltage (V)")
    axes[2].set_title("closed-loop commands: peak " + ", ".join(
        f"{tail} {closed['peak_voltage_v'][tail]:.1f} V" for tail in TAILS) + "; mean |P| " + ", ".join(
        f"{tail} {1e3 * closed['mean_power_w'][tail]:.3f} mW" for tail in TAILS), fontsize=10)
    axes[2].legend(loc="upper right")
    fig.suptitle(f"Parametric excitation {summary['base_accel_amplitude_g']:g} g at "
                 f"{summary['excitation_frequency_hz']:g} Hz: open loop and cubic velocity feedback "
                 f"(G = {closed['cubic_gain_s_per_ue2']:g} s/ue^2) on both tails")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot(path: pathlib.Path, t: np.ndarray, strain: np.ndarray, summary: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 8), constrained_layout=True)
    for ax, i, tail in ((axes[0], 0, "right"), (axes[1], 1, "left")):
        ax.plot(t, strain[:, i], lw=0.4, color="C0" if i == 0 else "C1")
        ax.set_ylabel(f"{tail} tail strain (ue)")
        ax.set_title(f"{tail} tail: steady amplitude {summary['steady_amplitude_ue'][tail]:.1f} ue", fontsize=10)
    axes[1].set_xlabel("time (s)")
    zoom = t > t[-1] - 0.5
    axes[2].plot(t[zoom], strain[zoom, 0], label="right", color="C0")
    axes[2].plot(t[zoom], strain[zoom, 1], label="left", color="C1")
    axes[2].set_xlabel("time (s)")
    axes[2].set_ylabel("strain (ue)")
    axes[2].legend(loc="upper right")
    axes[2].set_title(f"last 0.5 s: {summary['phase_relation']} "
                      f"(left - right = {summary['phase_left_minus_right_deg']:.0f} deg)", fontsize=10)
    fig.suptitle(f"Parametric excitation {summary['base_accel_amplitude_g']:g} g at "
                 f"{summary['excitation_frequency_hz']:g} Hz, pluck {summary['pluck']['strain_ue']:g} ue "
                 f"on the {summary['pluck']['tail']} tail")
    fig.savefig(path, dpi=110)
    plt.close(fig)
