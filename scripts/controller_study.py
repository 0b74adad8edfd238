"""Print the numbers of the README's Controllers table (the closed loops tail_analysis's test_closed_loop asserts).

The scenarios are the public ones the tests assert on
(:mod:`tail_analysis.closed_loop_scenarios`), so the table and the tests cannot
drift apart. ROS-free; about two minutes on a quiet machine.

Usage: source scripts/env.sh && python scripts/controller_study.py
"""

from __future__ import annotations

import numpy as np

from tail_analysis import closed_loop_scenarios as t


def _fmt(a) -> str:
    return " / ".join(f"{x:.2f}" for x in np.atleast_1d(a))


def main() -> None:
    cubic = {"law": "cubic_velocity", "cubic_velocity.gain_s_per_ue2": t.CUBIC_GAIN}
    open_loop = t.amplitudes(t.open_loop_parametric(), 12.0, 14.0, 9.0)
    closed = t.amplitudes(t.run(t.parametric(), 6.0, cubic)[0], 4.0, 6.0, 9.0)
    print(f"parametric 3 g 18 Hz: open loop {_fmt(open_loop)} ue; cubic G = {t.CUBIC_GAIN:g}: {_fmt(closed)} ue "
          f"({_fmt(100 * closed / open_loop)} %)")
    for gain in (0.25 * t.CUBIC_GAIN, t.CUBIC_GAIN, 4 * t.CUBIC_GAIN):
        r, _ = t.run(t.parametric(pluck_ue=1.0), 5.0, {**cubic, "cubic_velocity.gain_s_per_ue2": gain})
        print(f"  cubic G = {gain:g}: settling {_fmt([t.settling_time_s(r.t_s, r.strain_ue[:, i], 9.0) for i in (0, 1)])} s")
    print(f"parametric threshold: open {t.floquet_threshold_g(0.0):.3f} g, linear G = {t.LINEAR_GAIN:g}: "
          f"{t.floquet_threshold_g(t.LINEAR_GAIN / 2):.3f} g")
    linear = {"law": "linear_velocity", "linear_velocity.gain_per_s": t.LINEAR_GAIN}
    r, _ = t.run(t.parametric(3.0, pluck_ue=30.0, both=True), 8.0, linear)
    print(f"  3 g, 30 ue plucks: linear {_fmt(t.amplitudes(r, 6.0, 8.0, 9.0))} ue")
    program = t.sweep(6.0, 1.0)
    sweep = t.sweep_amplitudes(program, t.run(program, program.duration_s)[0])
    print(f"primary 1 g sweep: open loop peak {_fmt(np.max(list(sweep.values()), axis=0))} ue, "
          f"jump {t.jump(sweep, 0):.2f}")
    program = t.sweep(2.0, 0.5)
    for gain in (5.0, 11.0, 17.0, 23.0):
        sweep = t.sweep_amplitudes(program, t.run(program, program.duration_s,
                                                    {"law": "linear_velocity", "linear_velocity.gain_per_s": gain})[0])
        print(f"  linear G = {gain:g}: peak {_fmt(np.max(list(sweep.values()), axis=0))} ue, "
              f"jump {t.jump(sweep, 0):.3f} / {t.jump(sweep, 1):.3f}")
    print(f"PPF 0.33 g at 9 Hz: open loop {_fmt(t.open_loop_primary(0.33))} ue")
    for label, changes in (("tuned", {}), ("zeta 0.05", {"damping_ratio": 0.05}), ("zeta 0.2", {"damping_ratio": 0.2}),
                           ("-2 rad/s", {"detuning_rad_s": -2.0}), ("+2 rad/s", {"detuning_rad_s": 2.0})):
        print(f"  {label}: {_fmt(t.ppf(**changes)[0])} ue")
    print(f"  estimated tuning: {_fmt(t.ppf(seconds=5.0, tuning='estimated')[0])} ue")
    for scenario in ("hammer", "off_design"):
        comparison = t.estimator_comparison(scenario)
        print(f"velocity estimators, linear G = 5, {scenario}: " + "; ".join(
            f"{method} deviation {_fmt(dev)}, velocity error {err:.3f}" for method, (dev, err) in comparison.items()))
    for amplitude_g in (0.2, 0.4):
        r, _ = t.run(t.primary(amplitude_g), 8.0, {"law": "saturation"})
        print(f"saturation absorber {amplitude_g:g} g: {_fmt(t.amplitudes(r, 6.0, 8.0, t.PRIMARY_HZ))} ue "
              f"(open loop {_fmt(t.open_loop_primary(amplitude_g))} ue)")


if __name__ == "__main__":
    main()
