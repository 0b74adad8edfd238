"""train_neurocontroller: train chapter 4's emulators and neurocontrollers on the simulated rig, write weight files.

The seeded, documented command that produces the shipped weights
(``config/neural_weights_right.json``, ``..._left.json``)::

    train_neurocontroller --output-dir ros2_ws/src/tail_controllers/config

Data (ch. 4.4, choices where the dissertation is silent in brackets): the
rig at 1 ms sampling (``sample_rate_hz`` 1000), the shaker at 3.5 g and
18 Hz, [4 runs of 12 s, each plucking one tail at 0.5 s -- right 5 ue,
left 5 ue, right -3 ue, left 10 ue -- so that the records hold both growth
and steady state], both tails driven by :class:`~tail_analysis.neural_training.data.UniformRandomInput`
of +/- 200 V (the safety layer's default limit) with seeds 10 (s + j) + i
(run j, tail i, ``--seed`` s, default 0), measurement-noise seed s + j + 1;
[and per tail a decay run: the shaker off, the tail plucked to 3 ue, +/- 50 V
random input on both tails, data seed s + 100 + j]. Then per tail: the
emulator (:func:`~tail_analysis.neural_training.training.train_emulator`: the
training runs, decay windows from the tail's decay run, 4 restarts kept by
the validation error), and a neurocontroller for each reference model --
``zero`` and ``oscillator`` (damping ratio 0.707 at the tail's natural
frequency) -- through the frozen emulator
(:func:`~tail_analysis.neural_training.training.train_controller`, settings
:data:`CONTROLLER_SETTINGS`: the zero reference from states of the records,
the oscillator reference from free oscillations inside the PZT's authority).
The emulator is validated on a 16 s proportional-derivative run (ch. 4.5;
kp 0.1 V/ue, kd 0.002 V s/ue) and the figures are kept in the file's
training metadata.

Bad arguments: one line on stderr, exit code 2, nothing written.
"""

from __future__ import annotations

import dataclasses

from tail_common.config import to_mapping
from tail_common.parameters import TAILS, PlantParameters
from tail_controllers.neural_weights import NeuralWeights
from tail_controllers.neuro_models import REFERENCE_KINDS, ReferenceModel
from tail_model.rig import RigConfig, load_rig_config

from .data import ProportionalDerivativeInput, UniformRandomInput, simulated_run
from .training import (
    EmulatorSettings,
    NeurocontrollerTrainingSettings,
    emulator_errors,
    train_controller,
    train_emulator,
)

__all__ = ["TRAINING_PLUCKS", "DECAY_PLUCKS", "CONTROLLER_SETTINGS", "training_rig", "training_runs", "decay_runs",
           "validation_run", "reference_model", "train_tail"]

#: (tail, strain ue) plucked at 0.5 s in each training run.
TRAINING_PLUCKS = (("right", 5.0), ("left", 5.0), ("right", -3.0), ("left", 10.0))
#: Decay runs (no shaker): (tail, strain ue) plucked at 0.5 s, one run per tail, and their random input (V).
DECAY_PLUCKS = (("right", 3.0), ("left", 3.0))
DECAY_INPUT_V = 50.0
#: Seed offset of the decay runs' data seeds (training runs use seed .. seed + 3).
DECAY_SEED_OFFSET = 100
#: How each reference's neurocontroller is trained (module docstring); the seed is set from ``--seed``.
CONTROLLER_SETTINGS = {
    "zero": NeurocontrollerTrainingSettings(),
    "oscillator": NeurocontrollerTrainingSettings(initial_state_source="free_oscillation", horizon_s=0.1,
                                                  initial_states=128,
                                                  linear_start=True),
}
#: Sample rate of the training data and of the networks (the dissertation's 1 ms), Hz.
TRAINING_SAMPLE_RATE_HZ = 1000.0
#: Damping ratio of the oscillator reference (ch. 4.6).
OSCILLATOR_DAMPING_RATIO = 0.707
#: Validation run: proportional and derivative gains (V/ue, V s/ue), duration (s), seed.
VALIDATION_PD = (0.1, 0.002)
VALIDATION_DURATION_S = 16.0
VALIDATION_SEED = 99


def training_rig(rig: RigConfig | None = None) -> RigConfig:
    """The shipped rig at the networks' 1 kHz sample rate."""
    return dataclasses.replace(rig or load_rig_config(), sample_rate_hz=TRAINING_SAMPLE_RATE_HZ)


def training_runs(plant: PlantParameters, rig: RigConfig, amplitude_g: float, frequency_hz: float,
                  duration_s: float, voltage_v: float, seed: int, plucks=TRAINING_PLUCKS):
    """The training runs (module docstring): uniform random input on both tails, one pluck each."""
    return [simulated_run(plant, dataclasses.replace(rig, seed=seed + j + 1), amplitude_g, frequency_hz, duration_s,
                          {t: UniformRandomInput(voltage_v, 10 * (seed + j) + i) for i, t in enumerate(TAILS)},
                          pluck_tail=tail, pluck_strain_ue=strain)
            for j, (tail, strain) in enumerate(plucks)]


def decay_runs(plant: PlantParameters, rig: RigConfig, duration_s: float, seed: int):
    """The small-amplitude decay runs (module docstring): no shaker, +/- 50 V random input, one 3 ue pluck each."""
    return training_runs(plant, rig, 0.0, 18.0, duration_s, DECAY_INPUT_V, seed + DECAY_SEED_OFFSET,
                         plucks=DECAY_PLUCKS)


def validation_run(plant: PlantParameters, rig: RigConfig, amplitude_g: float, frequency_hz: float,
                   voltage_limit_v: float):
    """The proportional-derivative validation run (ch. 4.5) on both tails."""
    kp, kd = VALIDATION_PD
    return simulated_run(plant, dataclasses.replace(rig, seed=VALIDATION_SEED), amplitude_g, frequency_hz,
                         VALIDATION_DURATION_S,
                         {t: ProportionalDerivativeInput(kp, kd, rig.sample_rate_hz, voltage_limit_v) for t in TAILS})


def reference_model(kind: str, plant: PlantParameters, tail: str, sample_rate_hz: float) -> ReferenceModel:
    """The ``zero`` or ``oscillator`` (zeta 0.707 at the tail's natural frequency) reference."""
    if kind == "zero":
        return ReferenceModel("zero", sample_rate_hz, plant.tail(tail).natural_frequency_hz, 0.0)
    return ReferenceModel("oscillator", sample_rate_hz, plant.tail(tail).natural_frequency_hz,
                          OSCILLATOR_DAMPING_RATIO)


def train_tail(tail: str, records, plant: PlantParameters, emulator_settings: EmulatorSettings,
               controller_settings: NeurocontrollerTrainingSettings | dict, kinds=REFERENCE_KINDS, validation=None,
               training: dict | None = None, decay_records=()) -> NeuralWeights:
    """One tail's emulator and neurocontrollers from its records.

    ``validation``: the record the emulator is scored on (and its restarts
    chosen by); ``decay_records``: the tail's small-amplitude records;
    ``controller_settings``: one for every reference or a mapping by kind.
    """
    records, decay_records = list(records), list(decay_records)
    rate = records[0].sample_rate_hz
    select_by = None if validation is None else (lambda emulator: emulator_errors(emulator, validation)[1])
    emulator_fit = train_emulator(records, emulator_settings, decay_records=decay_records, validation_error=select_by)
    info = dict(training or {})
    info["emulator"] = {"settings": to_mapping(emulator_settings), "rms_history": list(emulator_fit.history),
                        "records": [r.description for r in records],
                        "decay_records": [r.description for r in decay_records],
                        "seed": emulator_fit.seed,
                        "restarts": [{"seed": seed, "final_rms": rms, "validation_free_run_error": error}
                                     for seed, rms, error in emulator_fit.restart_errors]}
    if validation is not None:
        one_step, free_run = emulator_errors(emulator_fit.emulator, validation)
        info["emulator"]["validation"] = {"record": validation.description,
                                          "one_step_error_fraction_of_range": one_step,
                                          "free_run_2s_error_fraction_of_range": free_run}
    controllers, references, controller_training = {}, {}, {}
    for kind in kinds:
        reference = reference_model(kind, plant, tail, rate)
        settings = controller_settings[kind] if isinstance(controller_settings, dict) else controller_settings
        fit = train_controller(emulator_fit.emulator, records, reference, settings)
        controllers[kind], references[kind] = fit.controller, reference
        controller_training[kind] = {"settings": to_mapping(settings), "initial_cost": fit.initial_cost,
                                     "final_cost": fit.final_cost, "iterations": fit.iterations}
    return NeuralWeights(tail, rate, emulator_fit.emulator, controllers, references, info, controller_training)
