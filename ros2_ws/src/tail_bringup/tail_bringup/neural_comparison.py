"""The main job's neural mode: chapter 4's neurocontroller beside cubic velocity feedback, through the node graph.

``main_job --neural`` runs the parametric resonance of the main job (shaker
at ``--amplitude-g``, ``--frequency-hz``, one pluck) three times through the
node graph, each recorded into a bag and reported from the bag read back:
open loop, cubic velocity feedback (``--cubic-gain-s-per-ue2``) and the
neurocontroller (``law:=neural`` with the shipped weights and the reference
``--neural-reference``), both control laws on both tails from the start.
It prints and writes (``neural_comparison.json`` in ``--output-dir``) each
run's steady amplitudes (harmonic fit at W/2 over the last 2 s), the
reduction against the open loop, and each PZT's peak voltage.

Choices (where the dissertation is silent): all three runs use the rig at 1 kHz, the
sample rate the networks were trained at (cubic feedback too, so that the
comparison differs in the law only); each run lasts ``--min-duration-s``
of rig time (default 10 s: both laws hold the tails down from the start,
the open loop settles by then at 3 g); the controllers answer through the
same safety layer as every law.
"""

from __future__ import annotations

import json
import pathlib
import time

import numpy as np

from tail_bags.reader import read_bag
from tail_common.parameters import TAILS
from tail_common.signal_fits import harmonic_fit
from tail_excitation.generator_settings import GeneratorSettings

from .graph_spec import ControllerSpec, GraphSpec, PlantSpec
from .recorded_run import Recording, record_run
from .run_output import watched_run

__all__ = ["NEURAL_SAMPLE_RATE_HZ", "FIT_WINDOW_S", "run_neural_comparison", "print_neural_comparison"]

#: Rig sample rate of the neural mode (that of the shipped networks), Hz.
NEURAL_SAMPLE_RATE_HZ = 1000.0
#: Window at the end of each run over which the steady amplitude is fitted, s.
FIT_WINDOW_S = 2.0


def _steady(bag: pathlib.Path, response_hz: float) -> dict:
    record = read_bag(bag)
    t = record.t_s
    last = t > t[-1] - FIT_WINDOW_S
    return {
        "steady_amplitude_ue": {tail: harmonic_fit(t[last], record.strain_ue[last, i], response_hz).amplitude
                                for i, tail in enumerate(TAILS)},
        "peak_voltage_v": {tail: float(np.nanmax(np.abs(record.voltage_v[:, i]), initial=0.0))
                           for i, tail in enumerate(TAILS)},
        "rig_time_s": float(t[-1]),
    }


def run_neural_comparison(spec, program_file: pathlib.Path) -> dict:
    """Open loop, cubic velocity feedback and the neurocontroller (module docstring); the summary."""
    out = pathlib.Path(spec.output_dir)
    response_hz = 0.5 * spec.frequency_hz
    rate = {"sample_rate_hz": NEURAL_SAMPLE_RATE_HZ}
    laws = {
        "open_loop": {"law": "zero", **rate},
        "cubic_velocity": {"law": "cubic_velocity", "cubic_velocity.gain_s_per_ue2": spec.cubic_gain_s_per_ue2,
                           **rate},
        "neural": {"law": "neural", "neural.reference": spec.neural_reference, **rate},
    }
    summary = {"experiment": "principal parametric resonance, neurocontroller against cubic velocity feedback",
               "base_accel_amplitude_g": spec.amplitude_g, "excitation_frequency_hz": spec.frequency_hz,
               "response_frequency_hz": response_hz, "sample_rate_hz": NEURAL_SAMPLE_RATE_HZ,
               "neural_reference": spec.neural_reference, "runs": {}, "fault": None}
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    for name, params in laws.items():
        bag = pathlib.Path(spec.bag_dir) / f"main_job_neural_{name}_{stamp}"
        plant = PlantSpec.from_parameters({"rig.seed": spec.seed, "rig.sample_rate_hz": NEURAL_SAMPLE_RATE_HZ})
        graph = GraphSpec(plant,
                          GeneratorSettings(program_file=str(program_file)), {t: ControllerSpec(params) for t in TAILS})
        log_dir = out / f"logs_neural_{name}"
        with watched_run(name.replace("_", " "), log_dir, spec.min_duration_s) as progress:
            run = record_run(graph, Recording(bag, spec.min_duration_s, processes=spec.processes, log_dir=log_dir,
                                              security=spec.security),
                             domain_id=spec.ros_domain_id, progress=progress)
        result = {**_steady(bag, response_hz), "wall_time_s": run.wall_s, "fault": run.fault, "bag": str(bag)}
        summary["runs"][name] = result
        summary["fault"] = summary["fault"] or run.fault
        if run.fault:
            break
    open_loop = summary["runs"]["open_loop"]["steady_amplitude_ue"]
    for name, result in summary["runs"].items():
        result["reduction_percent"] = {t: 100.0 * (1.0 - result["steady_amplitude_ue"][t] / open_loop[t])
                                       if open_loop[t] > 0 else 0.0 for t in TAILS}
    (out / "neural_comparison.json").write_text(json.dumps(summary, indent=2))
    return summary


def print_neural_comparison(summary: dict, output_dir: str) -> None:
    """The comparison as the main job prints it."""
    print(f"parametric resonance, {summary['base_accel_amplitude_g']:g} g at "
          f"{summary['excitation_frequency_hz']:g} Hz, rig at {summary['sample_rate_hz']:g} Hz; "
          f"neurocontroller reference: {summary['neural_reference']}")
    for name, r in summary["runs"].items():
        a, red, v = r["steady_amplitude_ue"], r["reduction_percent"], r["peak_voltage_v"]
        print(f"  {name:15s} steady amplitude right {a['right']:7.2f} ue, left {a['left']:7.2f} ue"
              + ("" if name == "open_loop" else
                 f"; reduction right {red['right']:.1f} %, left {red['left']:.1f} %; peak voltage right "
                 f"{v['right']:.1f} V, left {v['left']:.1f} V")
              + f"  ({r['rig_time_s']:.1f} s rig time in {r['wall_time_s']:.1f} s wall)")
    if summary["fault"]:
        print(f"  fault: {summary['fault']}")
    print(f"  wrote {output_dir}/neural_comparison.json")
