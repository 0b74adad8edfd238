"""The README's Neural-network control figures, from the shipped weight files on the true plant (simulate()).

    source scripts/env.sh && python scripts/neural_control_study.py      # about half a minute

Prints the emulators' validation figures (kept in the weight files), the 3 g
suppression for both references, the ch. 4.7 generalization case, and the
oscillator reference's decay of a 4 ue pluck at rest (0 g) against
the reference oscillator released from rest at 4 ue, both as running maxima of |strain|.
"""

from __future__ import annotations

import dataclasses
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
for pkg in ("tail_plant_sim", "tail_controllers"):
    sys.path.insert(0, str(ROOT / "ros2_ws" / "src" / pkg))

import numpy as np  # noqa: E402
from tail_controllers.core import make_controllers  # noqa: E402
from tail_controllers.neural_weights import load_weights, shipped_weights_path  # noqa: E402
from tail_controllers.train_neurocontroller import reference_model, training_rig  # noqa: E402
from tail_plant_sim.excitation import PluckEvent, sine_program  # noqa: E402
from tail_plant_sim.parameters import TAILS, load_plant_parameters  # noqa: E402
from tail_plant_sim.simulation import simulate  # noqa: E402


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
              f"{v[1]:.0f} V rms; 4 ue pluck, envelope at 0, 20, 40, 80 ms vs the reference's:")
        for i, (tail, k0) in enumerate((("right", 3000), ("left", 4000))):
            y = r.strain_ue[k0:k0 + 200, i]
            envelope = [float(np.abs(y[k:]).max()) for k in (0, 20, 40, 80)]
            # The reference released from rest at the pluck's 4 ue, measured the same way (running max of
            # |r|): for zeta = 0.707 that is not 4 exp(-zeta w t) -- r = 4 sqrt(2) exp(-zeta w t) cos(w_d t - pi/4).
            r_ref = reference_model("oscillator", plant, tail, rig.sample_rate_hz).response(
                np.array(4.0), np.array(4.0), 200)
            expected = [float(np.abs(r_ref[k:]).max()) for k in (0, 20, 40, 80)]
            print(f"    {tail}: " + ", ".join(f"{a:.2f}" for a in envelope) + "  reference "
                  + ", ".join(f"{a:.2f}" for a in expected))


if __name__ == "__main__":
    main()
