"""The README's Neural-network control figures, from the shipped weight files on the true plant (simulate()).

    source scripts/env.sh && python scripts/neural_control_study.py      # about a minute

Prints the emulators' validation figures (kept in the weight files) and on
two held-out PD runs, the 3 g suppression for both references, the ch. 4.7
generalization case, the networks at rest and the zero reference's pluck
decay (0 g), and the oscillator reference's decay after switch-on against
the reference envelope (``tail_analysis.neural_training.reference_decay``) at 3 g and 0 g.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tail_analysis.neural_training.data import (
    ProportionalDerivativeInput,
    records_from_run,
    simulated_run,
)
from tail_analysis.neural_training.reference_decay import reference_decay
from tail_analysis.neural_training.train_neurocontroller import VALIDATION_DURATION_S, VALIDATION_PD, training_rig
from tail_analysis.neural_training.training import emulator_errors
from tail_common.parameters import TAILS, load_plant_parameters
from tail_controllers.core import make_controllers
from tail_controllers.neural_weights import load_weights, shipped_weights_path
from tail_excitation.programs import PluckEvent, sine_program
from tail_model.simulation import simulate


def main() -> None:
    plant, rig = load_plant_parameters(), training_rig()
    for tail in TAILS:
        v = load_weights(shipped_weights_path(tail), tail, rig.sample_rate_hz).training["emulator"]["validation"]
        print(f"{tail} emulator on the PD run: one-step {100 * v['one_step_error_fraction_of_range']:.2f} %, "
              f"free run 2 s {100 * v['free_run_2s_error_fraction_of_range']:.1f} % of the strain range")

    def neural(reference, case_rig=rig):
        return make_controllers(plant, case_rig, {"law": "neural", "neural.reference": reference})

    def peak(result, first=-2000, last=None):
        return np.abs(result.strain_ue[first:last]).max(axis=0)

    def vrms(result, first=-2000, last=None):
        return np.sqrt(np.mean(result.voltage_v[first:last] ** 2, axis=0))

    program = sine_program(3.0, 18.0, plucks=(PluckEvent(0.5, "right", 5.0),))
    open_peak = peak(simulate(plant, rig, program, 10.0, {}))
    print(f"3 g, 18 Hz open loop: {open_peak[0]:.1f} / {open_peak[1]:.1f} ue (last 2 s peak)")
    for reference in ("zero", "oscillator"):
        closed = simulate(plant, rig, program, 10.0, neural(reference))
        p, v = peak(closed), vrms(closed)
        print(f"  {reference:10s}: {p[0]:.2f} / {p[1]:.2f} ue ({100 * p[0] / open_peak[0]:.1f} / "
              f"{100 * p[1] / open_peak[1]:.1f} %), {v[0]:.0f} / {v[1]:.0f} V rms, "
              f"peak {np.abs(closed.voltage_v).max():.0f} V")

    low = dataclasses.replace(rig, initial_strain_ue=(165.0, 85.0))
    o = peak(simulate(plant, low, sine_program(3.2, 17.0), 12.0, {}))
    c = peak(simulate(plant, low, sine_program(3.2, 17.0), 12.0, neural("zero")))
    print(f"17 Hz, 3.2 g on the in-phase solution: open {o[0]:.1f} / {o[1]:.1f} ue, zero-reference network "
          f"{c[0]:.2f} / {c[1]:.2f} ue")
    high = dataclasses.replace(rig, initial_strain_ue=(191.0, -605.0))
    o = peak(simulate(plant, high, sine_program(3.2, 17.0), 12.0, {}))
    c = peak(simulate(plant, high, sine_program(3.2, 17.0), 12.0, neural("zero")))
    print(f"17 Hz, 3.2 g started on the out-of-phase solution: open {o[0]:.1f} / {o[1]:.1f} ue, network "
          f"{c[0]:.1f} / {c[1]:.1f} ue")

    plucks = (PluckEvent(3.0, "right", 4.0), PluckEvent(4.0, "left", 4.0))
    for reference in ("zero", "oscillator"):
        r = simulate(plant, rig, sine_program(0.0, 18.0, plucks=plucks), 5.0, neural(reference))
        rest, v = peak(r, 2000, 3000), vrms(r, 2000, 3000)
        print(f"0 g, {reference} reference: at rest (2-3 s) peak {rest[0]:.2f} / {rest[1]:.2f} ue at {v[0]:.0f} / "
              f"{v[1]:.0f} V rms")
        if reference == "zero":
            print("  4 ue pluck with the law on, envelope (running max of |strain|) at 0, 20, 40 ms:")
            for i, (tail, k0) in enumerate((("right", 3000), ("left", 4000))):
                y = r.strain_ue[k0:k0 + 200, i]
                print(f"    {tail}: " + ", ".join(f"{float(np.abs(y[k:]).max()):.2f}" for k in (0, 20, 40)))

    print("oscillator reference, switched on 0.1 s after a pluck (tail_analysis.neural_training.reference_decay): true-strain "
          "envelope vs the reference's from the same state at 0, 10, ... 50 ms")
    for amplitude_g in (3.0, 0.0):
        for pluck_ue in (2.0, 3.0):
            decays = reference_decay(plant, rig, lambda: make_controllers(
                plant, rig, {"law": "neural", "neural.reference": "oscillator", "enabled": False,
                             "transfer_time_s": 0.0}), 0.707, amplitude_g, pluck_ue)
            for tail, d in decays.items():
                print(f"  {amplitude_g:g} g, {pluck_ue:g} ue pluck, {tail} (A0 {d.start_amplitude_ue:.2f} ue): "
                      + " ".join(f"{a:.2f}" for a in d.envelope_ue) + " | reference "
                      + " ".join(f"{a:.2f}" for a in d.reference_ue) + " | error "
                      + " ".join(f"{100 * e:+.0f}" for e in d.errors) + f" % (worst {100 * d.worst_error:.0f} %); "
                      f"peak {d.peak_voltage_v:.0f} V, residual {d.residual_ue:.2f} ue")

    def left_only(right_law):  # the left tail's network with the right tail's controller on or off
        def cores():
            out = make_controllers(plant, rig, {"law": "neural", "neural.reference": "oscillator", "enabled": False,
                                                "transfer_time_s": 0.0})
            if right_law == "zero":
                out.update(make_controllers(plant, rig, {"law": "zero", "enabled": False}, tails=("right",)))
            return out
        return cores

    for amplitude_g in (3.0, 0.0):
        worst = {law: [100 * reference_decay(plant, rig, left_only(law), 0.707, amplitude_g, pluck)["left"].worst_error
                       for pluck in (2.0, 3.0)] for law in ("neural", "zero")}
        print(f"  {amplitude_g:g} g, left tail's worst error (2 / 3 ue plucks): right controller on "
              f"{worst['neural'][0]:.1f} / {worst['neural'][1]:.1f} %, off {worst['zero'][0]:.1f} / "
              f"{worst['zero'][1]:.1f} %")

    kp, kd = VALIDATION_PD
    for seed, (tail, strain) in ((98, ("left", 4.0)), (97, ("right", -4.0))):
        run = simulated_run(plant, dataclasses.replace(rig, seed=seed), 3.5, 18.0, VALIDATION_DURATION_S,
                            {t: ProportionalDerivativeInput(kp, kd, rig.sample_rate_hz, 200.0) for t in TAILS},
                            pluck_tail=tail, pluck_strain_ue=strain)
        errors = [emulator_errors(load_weights(shipped_weights_path(t), t, rig.sample_rate_hz).emulator,
                                  records_from_run(run, "held out", (t,))[t]) for t in TAILS]
        print(f"held-out PD run (seed {seed}, {tail} plucked {strain:g} ue): emulator one-step "
              f"{100 * errors[0][0]:.2f} / {100 * errors[1][0]:.2f} %, free run 2 s {100 * errors[0][1]:.1f} / "
              f"{100 * errors[1][1]:.1f} % of the range (right / left)")


if __name__ == "__main__":
    main()
