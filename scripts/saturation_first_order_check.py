"""Do the saturation presets' stable first-order responses exist in the full ODE? Backs the README's finding.

For every curve of the given presets (default ``fig7_1``, ``fig7_3``, ``fig7_5``: the saturation absorber at
3.3 g), every stable part of every first-order branch is sampled (``--per-branch`` points), and at each point

* the harmonic balance of the plant ODE is solved by Newton from the first-order state (the ODE's periodic
  response nearest it): its tail amplitudes and largest Floquet exponent;
* the plant ODE with the continuous-time law (``closed_loop.CaseBatch``, batch RK4 at 0.5 ms) is integrated for
  ``--duration-s`` from the first-order state, and from rest with the filters seeded at
  ``closed_loop.ABSORBER_SEED_UE``: whether and when it leaves the potential well (1.25 x its edge).

It also prints the static part of the filter feedback at the first-order state, which first order drops: the
tails' deflection u_dc = K^-1 (2 G w a_f^2) (K the tails' linear stiffness matrix; cubic terms left out) and the
filter stiffness it leaves, w_f^2 - 4 w_f u_dc, relative to w_f^2.

Usage: ``source scripts/env.sh && python scripts/saturation_first_order_check.py [fig7_1 ...]`` (about a
minute of CPU per preset).
"""

from __future__ import annotations

import argparse

import numpy as np

from tail_analysis.closed_loop import ABSORBER_SEED_UE, CaseBatch, state_from_modulation
from tail_analysis.continuation import trace_diagram
from tail_analysis.equilibria import newton
from tail_analysis.harmonic_balance import HarmonicBalanceSystem
from tail_analysis.modulation import ModulationSystem
from tail_analysis.response_curves import load_presets
from tail_common.errors import ConvergenceError
from tail_common.parameters import load_plant_parameters
from tail_model.integrator import integrate
from tail_model.model import ModelCoefficients, escape_limits_ue


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("presets", nargs="*", default=["fig7_1", "fig7_3", "fig7_5"])
    p.add_argument("--per-branch", type=int, default=5, help="stable points sampled per first-order branch")
    p.add_argument("--duration-s", type=float, default=5.0)
    args = p.parse_args()
    plant = load_plant_parameters()
    c = ModelCoefficients.from_parameters(plant)
    stiffness = np.array([[c.stiffness_1, -c.coupling], [-c.coupling, c.stiffness_2]])
    presets = load_presets()
    print("| preset | curve | frequency (Hz) | first order: tails / filters (ue) | static tail deflection (ue) | "
          "filter stiffness left / w_f^2 | ODE periodic response nearest: tails (ue), largest Floquet exponent (1/s) "
          "| ODE from first-order state | ODE from rest |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.presets:
        preset = presets[name]
        for label, case in preset.curves:
            theory = trace_diagram(ModulationSystem(plant, case), preset.parameter, preset.parameter_range,
                                   preset.continuation)
            hb = HarmonicBalanceSystem(plant, case, preset.harmonic_balance)
            picks = []
            for b in theory.branches:
                rows = np.flatnonzero(b.stable)
                picks += [(b, int(k)) for k in rows[np.unique(np.linspace(0, rows.size - 1, min(
                    args.per_branch, rows.size)).astype(int))]] if rows.size else []
            if not picks:
                print(f"| {name} | {label} | - | no stable first-order response | | | | | |")
                continue
            cases, starts = [], []
            for b, k in picks:
                at = case.with_parameter(preset.parameter, float(b.parameter[k]))
                rest = np.zeros(8)
                rest[4:6] = ABSORBER_SEED_UE
                cases += [at, at]
                starts += [state_from_modulation(ModulationSystem(plant, at), b.x[k]), rest]
            batch = CaseBatch(plant, cases)
            tr = integrate(c, tuple(np.array(starts).T), 0.0, args.duration_s, 0.0005, batch.forcing,
                           record_every=100, feedback=batch.feedback, escape_limits_ue=escape_limits_ue(plant, 1.25))
            for j, (b, k) in enumerate(picks):
                value = float(b.parameter[k])
                a = b.amplitudes_ue[k]
                w_f = batch.feedback.filter_stiffness[:, 2 * j] ** 0.5
                force = 0.5 * batch.feedback.saturation_force[:, 2 * j] * a[2:4] ** 2  # 4 G w <u_f^2>
                u_dc = np.linalg.solve(stiffness, force)
                left = (w_f ** 2 - 4.0 * w_f * u_dc) / w_f ** 2
                s = hb.at(preset.parameter, value)
                x0 = s.from_modulation(b.x[k])
                try:
                    x = newton(s.rhs, s.jacobian, x0, tol=1e-10, scale=max(1.0, np.abs(x0).max()), max_iter=60)
                    exps = s.stability_eigenvalues(x).real
                    nearest = f"{s.amplitudes(x)[0]:.1f} / {s.amplitudes(x)[1]:.1f}, {exps.max():+.1f}"
                except ConvergenceError:
                    nearest = "Newton does not converge"
                runs = []
                for r in (2 * j, 2 * j + 1):
                    runs.append(f"escapes at {tr.escaped_at_s[r]:.2f} s" if tr.escaped[r] else
                                f"bounded over {args.duration_s:g} s")
                print(f"| {name} | {label} | {value:.3f} | {a[0]:.2f} / {a[1]:.2f} ; {a[2]:.1f} / {a[3]:.1f} | "
                      f"{u_dc[0]:.1f} / {u_dc[1]:.1f} | {left[0]:+.2f} / {left[1]:+.2f} | {nearest} | {runs[0]} | "
                      f"{runs[1]} |", flush=True)


if __name__ == "__main__":
    main()
