"""Batch engine throughput against scipy's DOP853 per trajectory, at equal accuracy, in one run.

Integrates ``--trajectories`` initial conditions (default 1000) of the full two-tail ODE
(parametric resonance, 3 g at 18 Hz; initial strains up to 40 % of each tail's well edge) for
``--seconds`` of simulated time with ``tail_model.integrator.integrate`` (fixed-step RK4 at
the rig's 0.5 ms, all trajectories as one batch), and the same ODE with ``solve_ivp(DOP853)``
one trajectory at a time on a sample of them.

Equal accuracy: on the sample, both are compared with DOP853 at rtol 1e-12 (the reference);
the RK4 batch's largest relative error (strain, over the record) fixes the target, and the
baseline uses the loosest DOP853 tolerance (1e-6 ... 1e-11) whose error does not exceed it.
Throughput is in *trajectory-steps per second*: simulated time over the 0.5 ms step, times
trajectories, per wall second (DOP853 takes fewer, longer steps; its count is converted the
same way, so the ratio is simulated trajectory-seconds per wall second).

Usage: ``source scripts/env.sh && python benchmarks/batch_engine.py [--trajectories 1000] [--seconds 2]
[--sample 10] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

from tail_common.parameters import load_plant_parameters
from tail_model.integrator import integrate
from tail_model.model import ModelCoefficients, derivatives

STEP_S = 0.0005
F_G, FREQ_HZ = 3.0, 18.0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trajectories", type=int, default=1000)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--sample", type=int, default=10, help="trajectories integrated one by one with DOP853")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    plant = load_plant_parameters()
    c = ModelCoefficients.from_parameters(plant)
    w = 2 * math.pi * FREQ_HZ
    rng = np.random.default_rng(0)
    n = args.trajectories
    u1 = rng.uniform(-0.4, 0.4, n) * plant.well_edge_ue("right")
    u2 = rng.uniform(-0.4, 0.4, n) * plant.well_edge_ue("left")
    zero = np.zeros(n)
    T = args.seconds
    n_steps = int(round(T / STEP_S))
    record = max(1, n_steps // 40)

    def shaker(t):
        return F_G * np.cos(w * t), 0.0, 0.0

    batch_times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        tr = integrate(c, (u1, zero, u2, zero), 0.0, T, STEP_S, shaker, record_every=record)
        batch_times.append(time.perf_counter() - t0)
    batch_rate = n * n_steps / statistics.median(batch_times)

    def rhs(t, y):
        return derivatives(c, y[0], y[1], y[2], y[3], F_G * math.cos(w * t), 0.0, 0.0)

    sample = range(min(args.sample, n))
    refs, scales, rk4_err = [], [], 0.0
    for i in sample:
        ref = solve_ivp(rhs, (0.0, T), [u1[i], 0.0, u2[i], 0.0], method="DOP853", rtol=1e-12, atol=1e-10,
                        t_eval=tr.t_s).y
        scale = np.abs(ref[[0, 2]]).max()
        refs.append(ref)
        scales.append(scale)
        rk4_err = max(rk4_err, np.abs(tr.state[:, [0, 2], i].T - ref[[0, 2]]).max() / scale)
    chosen = None
    for rtol in (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11):
        err = 0.0
        for i, ref, scale in zip(sample, refs, scales):
            y = solve_ivp(rhs, (0.0, T), [u1[i], 0.0, u2[i], 0.0], method="DOP853", rtol=rtol, atol=rtol * scale,
                          t_eval=tr.t_s).y
            err = max(err, np.abs(y[[0, 2]] - ref[[0, 2]]).max() / scale)
        if err <= rk4_err:
            chosen = (rtol, err)
            break
    if chosen is None:
        raise SystemExit("no DOP853 tolerance down to 1e-11 reaches the RK4 batch's accuracy")
    rtol, dop_err = chosen
    dop_times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        for i, scale in zip(sample, scales):
            solve_ivp(rhs, (0.0, T), [u1[i], 0.0, u2[i], 0.0], method="DOP853", rtol=rtol, atol=rtol * scale)
        dop_times.append((time.perf_counter() - t0) / len(sample))
    dop_rate = n_steps / statistics.median(dop_times)
    print(f"{n} trajectories x {T:g} s of the full ODE (3 g, 18 Hz), medians of {args.repeats} runs")
    print("| integrator | max relative error | trajectory-steps/s | ratio |")
    print("|---|---|---|---|")
    print(f"| batch RK4, 0.5 ms, {n} at once | {rk4_err:.1e} | {batch_rate:.3g} | {batch_rate / dop_rate:.0f} |")
    print(f"| solve_ivp DOP853 per trajectory, rtol {rtol:g} | {dop_err:.1e} | {dop_rate:.3g} | 1 |")


if __name__ == "__main__":
    main()
