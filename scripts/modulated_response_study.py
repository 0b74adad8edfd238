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
   balance, Floquet; :mod:`tail_analysis.ode_continuation`), and integrates the plant ODE at the frequency of the
   stable first-order orbit nearest ``--check-hz``, started from that orbit's point: over the second half, each
   tail's demodulated amplitude a(t) (:func:`~tail_analysis.modulated_responses.demodulated_amplitude`, the first
   order's sqrt(p^2 + q^2)) -- its range and modulation period against the first-order orbit's envelope and period.

Usage: ``source scripts/env.sh && python scripts/modulated_response_study.py [--check-hz 8.80]`` (a few minutes).
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.integrate import solve_ivp

from tail_analysis.closed_loop import CaseBatch, state_from_modulation
from tail_analysis.continuation import trace_diagram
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
    p.add_argument("--simulate-s", type=float, default=120.0, help="full-ODE integration time")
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
    # Full ODE: its Neimark-Sacker points on the saturated branch, and a direct simulation at the orbit's frequency.
    ode = trace_ode_diagram(plant, CASE, "frequency_hz", WINDOW, theory=theory)
    ns = sorted((sp for sp in ode.bifurcations("hopf")
                 if abs(sp.amplitudes_ue[0] - sp.amplitudes_ue[1]) < 0.5 and sp.amplitudes_ue[2:].min() > 1.0),
                key=lambda sp: sp.parameter)
    print("full ODE: Neimark-Sacker points of the saturated branch at "
          + (", ".join(f"{sp.parameter:.4f} Hz (tails {sp.amplitudes_ue[0]:.2f} ue)" for sp in ns) or "none found"))
    # The plant ODE from the first-order orbit's point (its state on the rotating frames at t = 0), integrated
    # long enough for the transient to die; the second half's demodulated tail amplitude a(t) -- the first
    # order's sqrt(p^2 + q^2) -- against the orbit's envelope and period.
    case = CASE.with_parameter("frequency_hz", lam)
    batch = CaseBatch(plant, [case])
    state = state_from_modulation(system, fam.x0[k])
    step = 0.0005
    tr = integrate(ModelCoefficients.from_parameters(plant), tuple(np.array([v]) for v in state), 0.0, args.simulate_s,
                   step, batch.forcing, record_every=2, feedback=batch.feedback,
                   escape_limits_ue=escape_limits_ue(plant, 1.25))
    if tr.escaped[0]:
        print(f"  full ODE from the orbit's point: escaped at {tr.escaped_at_s[0]:.2f} s")
        return
    omega = system.response_frequency_rad_s()[0]
    print(f"  full ODE integrated {args.simulate_s:g} s from the orbit's point (RK4, {1e3 * step:g} ms), demodulated "
          "tail amplitude over the second half against the first-order orbit:")
    print("| tail | envelope, full ODE (ue) | envelope, first order (ue) | modulation period, full ODE (s) | "
          "first order (s) |")
    print("|---|---|---|---|---|")
    for o, (name, row) in enumerate((("right", 0), ("left", 2))):
        t, amp = demodulated_amplitude(tr.t_s, tr.state[:, row, 0], omega)
        late = t > 0.5 * args.simulate_s
        period = modulation_period_s(t[late], amp[late])
        print(f"| {name} | {amp[late].min():.3f}-{amp[late].max():.3f} | {fam.envelope_min_ue[k, o]:.3f}-"
              f"{fam.envelope_max_ue[k, o]:.3f} | {period:.4f} | {fam.period_s[k]:.4f} |")


if __name__ == "__main__":
    main()
