"""Periodically modulated responses of the saturation absorber: first order (Hopf families) and the full ODE.

Case: primary resonance at 0.33 g, saturation absorbers (G = 1 1/(s ue), zeta = 0.2) tuned 2 rad/s below half the
excitation (absorber_offset_rad_s = -2), 8.6-9.8 Hz -- where the first-order theory has Hopf points on the saturated
branch. The script

1. traces the first-order diagram and continues the family of periodic orbits of the modulation equations from every
   Hopf point (:mod:`tail_analysis.modulated_responses`): frequency range, modulation period, amplitude envelope
   of each tail, stability;
2. confirms one orbit by direct integration of the modulation equations (DOP853 from a point of the orbit, 20
   periods): the orbit closes and keeps its envelope;
3. locates the full ODE's Neimark-Sacker points on the same (saturated) branch of periodic responses (harmonic
   balance, Floquet; :mod:`tail_analysis.ode_continuation`);
4. confirms a quasi-periodic response of the plant ODE by direct simulation at ``--attractor-hz`` (default 8.76 Hz,
   where the saturated state is unstable in both models, through a complex pair): the modulation equations and the
   plant ODE, each started from its own saturated steady state perturbed by 1 %, integrated ``--simulate-s``; over
   the second half each tail's amplitude (the ODE's strain demodulated at the excitation frequency,
   :func:`~tail_analysis.modulated_responses.demodulated_amplitude`): range and modulation period side by side.

Usage: ``source scripts/env.sh && python scripts/modulated_response_study.py [--check-hz 8.80] [--attractor-hz 8.76]``
(about 6 minutes on the shared machine).
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.integrate import solve_ivp

from tail_analysis.closed_loop import CaseBatch
from tail_analysis.continuation import _crossings, trace_diagram
from tail_analysis.equilibria import newton
from tail_analysis.modulated_responses import (ModulatedSettings, continue_from_hopf, demodulated_amplitude,
                                               modulation_period_s)
from tail_analysis.modulation import CaseConfig, ModulationSystem
from tail_analysis.ode_continuation import trace_ode_diagram
from tail_common.parameters import load_plant_parameters
from tail_model.integrator import integrate
from tail_model.model import ModelCoefficients, escape_limits_ue


CASE = CaseConfig(case="primary_saturation", amplitude_g=0.33, frequency_hz=9.0, gain=1.0, absorber_damping_ratio=0.2,
                  absorber_offset_rad_s=-2.0)
WINDOW = (8.6, 9.8)


def _envelope_of_orbit(system: ModulationSystem, x0: np.ndarray, period_s: float, periods: int = 20):
    sol = solve_ivp(lambda t, x: system.rhs(x), (0.0, periods * period_s), x0, method="DOP853", rtol=1e-10,
                    atol=1e-10, dense_output=True)
    t = np.linspace((periods - 1) * period_s, periods * period_s, 400)
    amps = system.amplitudes(sol.sol(t))
    return amps.min(axis=1), amps.max(axis=1), float(np.abs(sol.sol(periods * period_s) - x0).max())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check-hz", type=float, default=8.80,
                   help="look for the stable first-order orbit nearest this frequency (an unstable one if none)")
    p.add_argument("--orbits", type=int, default=40, help="orbits per family")
    p.add_argument("--simulate-s", type=float, default=160.0, help="integration time of the attractor comparison")
    p.add_argument("--attractor-hz", type=float, default=8.76,
                   help="frequency of the attractor comparison (inside both models' unstable interval)")
    args = p.parse_args()
    plant = load_plant_parameters()
    theory = trace_diagram(ModulationSystem(plant, CASE), "frequency_hz", WINDOW)
    seen, families = set(), []
    print("first order: families of modulated responses from the Hopf points")
    print("| Hopf (Hz) | tails at Hopf (ue) | family range (Hz) | period (s) | envelope right tail (ue) | stable orbits | end |")
    print("|---|---|---|---|---|---|---|")
    for h in theory.bifurcations("hopf"):
        key = (round(h.parameter, 4), tuple(np.round(h.amplitudes_ue, 1)))
        if key in seen:
            continue  # the symmetric image of a handled one
        seen.add(key)
        try:
            fam = continue_from_hopf(theory, h, ModulatedSettings(max_points=args.orbits))
        except Exception as err:  # a family that cannot start is reported, not fatal
            print(f"| {h.parameter:.4f} | {h.amplitudes_ue[0]:.2f} / {h.amplitudes_ue[1]:.2f} | could not start: {err} |"
                  " | | | |")
            continue
        families.append(fam)
        print(f"| {h.parameter:.4f} | {h.amplitudes_ue[0]:.2f} / {h.amplitudes_ue[1]:.2f} | {fam.parameter.min():.4f}-"
              f"{fam.parameter.max():.4f} | {fam.period_s.min():.3f}-{fam.period_s.max():.3f} | "
              f"{fam.envelope_min_ue[:, 0].min():.2f}-{fam.envelope_max_ue[:, 0].max():.2f} | "
              f"{int(fam.stable.sum())}/{len(fam.stable)} | {fam.end} |", flush=True)
    # The orbit nearest the check frequency on a family of the symmetric saturated state (both tails alike), a
    # stable one if there is one (the attractor a simulation can be compared with).
    candidates = [(not f.stable[k], abs(f.parameter[k] - args.check_hz), i, k) for i, f in enumerate(families)
                  for k in range(len(f.parameter)) if abs(f.hopf.amplitudes_ue[0] - f.hopf.amplitudes_ue[1]) < 0.5]
    *_, i, k = min(candidates)
    fam = families[i]
    lam = float(fam.parameter[k])
    system = ModulationSystem(plant, CASE.with_parameter("frequency_hz", lam))
    lo, hi, closure = _envelope_of_orbit(system, fam.x0[k], float(fam.period_s[k]))
    print(f"\nfirst-order orbit at {lam:.4f} Hz (family of the Hopf point at {fam.hopf.parameter:.4f} Hz): period "
          f"{fam.period_s[k]:.4f} s, envelope right {fam.envelope_min_ue[k, 0]:.3f}-{fam.envelope_max_ue[k, 0]:.3f} ue, "
          f"left {fam.envelope_min_ue[k, 1]:.3f}-{fam.envelope_max_ue[k, 1]:.3f} ue, "
          f"{'stable' if fam.stable[k] else 'unstable'}")
    print(f"  DOP853 of the modulation equations over 20 periods: closes to {closure:.2e} ue; last period's envelope right "
          f"{lo[0]:.3f}-{hi[0]:.3f}, left {lo[1]:.3f}-{hi[1]:.3f} ue")
    # Full ODE: its Neimark-Sacker points on the saturated branch.
    ode = trace_ode_diagram(plant, CASE, "frequency_hz", WINDOW, theory=theory)
    ns = sorted((sp for sp in ode.bifurcations("hopf")
                 if abs(sp.amplitudes_ue[0] - sp.amplitudes_ue[1]) < 0.5 and sp.amplitudes_ue[2:].min() > 1.0),
                key=lambda sp: sp.parameter)
    print("full ODE: Neimark-Sacker points of the saturated branch at "
          + (", ".join(f"{sp.parameter:.4f} Hz (tails {sp.amplitudes_ue[0]:.2f} ue)" for sp in ns) or "none found"))
    # Direct simulation at --attractor-hz, inside both models' unstable interval of the saturated state (first order
    # beyond its Hopf point at 8.734 Hz, the ODE between its Neimark-Sacker points): both started from their own
    # (unstable) saturated steady state with a 1 % seeded perturbation -- the modulation equations by DOP853, the
    # plant ODE by the batch RK4 at 0.5 ms -- and over the second half of the run each tail's amplitude a(t) (the
    # first order's sqrt(p^2 + q^2); for the ODE the demodulated strain,
    # :func:`~tail_analysis.modulated_responses.demodulated_amplitude`): its range and modulation period.
    f = args.attractor_hz
    m = ModulationSystem(plant, CASE.with_parameter("frequency_hz", f))
    saturated = []
    for b in theory.branches:
        for x in _crossings(b, f):
            x = newton(m.rhs, m.jacobian, x, tol=1e-11, scale=10.0)
            amps = m.amplitudes(x)
            if abs(amps[0] - amps[1]) < 0.5 and amps[2:].min() > 1.0:
                saturated.append(x)
    x = saturated[0]
    rng = np.random.default_rng(0)
    sol = solve_ivp(lambda t, y: m.rhs(y), (0.0, args.simulate_s), x * (1 + 0.01 * rng.standard_normal(x.size)),
                    method="DOP853", rtol=1e-9, atol=1e-9, dense_output=True)
    t_first = np.linspace(0.5 * args.simulate_s, args.simulate_s, 40000)
    a_first = m.amplitudes(sol.sol(t_first))
    hb = ode.system.at("frequency_hz", f)
    xh = newton(hb.rhs, hb.jacobian, hb.from_modulation(x), tol=1e-10, scale=10.0)
    exps = hb.stability_eigenvalues(xh)
    lead = int(np.argmax(exps.real))
    state = hb.ode_state(xh) * (1 + 0.01 * rng.standard_normal(8))
    case = CASE.with_parameter("frequency_hz", f)
    batch = CaseBatch(plant, [case])
    tr = integrate(ModelCoefficients.from_parameters(plant), tuple(np.array([v]) for v in state), 0.0, args.simulate_s,
                   0.0005, batch.forcing, record_every=2, feedback=batch.feedback,
                   escape_limits_ue=escape_limits_ue(plant, 1.25))
    eig = np.linalg.eigvals(m.jacobian(x))
    print(f"\nat {f:g} Hz: first-order saturated state {m.amplitudes(x)[0]:.3f} ue (largest eigenvalue "
          f"{eig.real.max():+.4f} {abs(eig[np.argmax(eig.real)].imag):+.3f}i 1/s); ODE periodic response "
          f"{hb.amplitudes(xh)[0]:.3f} / {hb.amplitudes(xh)[1]:.3f} ue (largest Floquet exponent "
          f"{exps.real[lead]:+.4f} {abs(exps[lead].imag):+.3f}i 1/s); both perturbed by 1 %, integrated "
          f"{args.simulate_s:g} s, second half:")
    if tr.escaped[0]:
        print(f"  full ODE escaped at {tr.escaped_at_s[0]:.2f} s")
        return
    print("| tail | amplitude range, full ODE (ue) | first order (ue) | modulation period, full ODE (s) | "
          "first order (s) |")
    print("|---|---|---|---|---|")
    for o, (name, row) in enumerate((("right", 0), ("left", 2))):
        t, amp = demodulated_amplitude(tr.t_s, tr.state[:, row, 0], 2.0 * math.pi * f)
        late = t > 0.5 * args.simulate_s
        print(f"| {name} | {amp[late].min():.3f}-{amp[late].max():.3f} | {a_first[o].min():.3f}-"
              f"{a_first[o].max():.3f} | {modulation_period_s(t[late], amp[late]):.4f} | "
              f"{modulation_period_s(t_first, a_first[o]):.4f} |")


if __name__ == "__main__":
    main()
