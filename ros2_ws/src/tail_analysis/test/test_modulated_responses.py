"""Modulated responses: periodic orbits of the modulation equations born at a Hopf point.

Checked by direct integration (of the modulation equations and of the plant ODE).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tail_analysis.closed_loop import CaseBatch, state_from_modulation
from tail_analysis.continuation import ContinuationSettings, _crossings, trace_diagram
from tail_analysis.equilibria import newton
from tail_analysis.harmonic_balance import HarmonicBalanceSystem
from tail_analysis.modulated_responses import (ModulatedSettings, continue_from_hopf, demodulated_amplitude,
                                               modulation_period_s)
from tail_analysis.modulation import CaseConfig, ModulationSystem
from tail_common.parameters import load_plant_parameters
from tail_model.integrator import integrate
from tail_model.model import ModelCoefficients, escape_limits_ue


PLANT = load_plant_parameters()
# Saturation absorbers tuned 2 rad/s below half the excitation: the saturated state has Hopf points (ch. 7, Fig 7.5).
CASE = CaseConfig(case="primary_saturation", amplitude_g=0.33, frequency_hz=9.0, gain=1.0, absorber_damping_ratio=0.2,
                  absorber_offset_rad_s=-2.0)


@pytest.fixture(scope="module")
def family():
    theory = trace_diagram(ModulationSystem(PLANT, CASE), "frequency_hz", (8.9, 9.4),
                           ContinuationSettings(newton_seed_values=3))
    # The Hopf point of the symmetric saturated state (both tails at the same amplitude) near 9.1 Hz.
    (hopf,) = [sp for sp in theory.bifurcations("hopf") if abs(sp.amplitudes_ue[0] - sp.amplitudes_ue[1]) < 0.01
               and 9.0 < sp.parameter < 9.2][:1]
    return theory, hopf, continue_from_hopf(theory, hopf, ModulatedSettings(max_points=4))


def test_the_family_starts_at_the_hopf_point_with_the_hopf_period(family):
    theory, hopf, fam = family
    eig = np.linalg.eigvals(theory.system.at("frequency_hz", hopf.parameter).jacobian(hopf.x))
    beta = abs(eig[np.argmin(np.abs(eig.real))].imag)
    # The first orbit (0.5 ue along the critical eigenvector) sits O(eps^2) off the Hopf point.
    assert fam.parameter[0] == pytest.approx(hopf.parameter, abs=5e-3)
    assert fam.period_s[0] == pytest.approx(2 * math.pi / beta, rel=0.01)
    # Near the Hopf point the envelope is a narrow band around the equilibrium's amplitudes, and it widens along
    # the family.
    width = fam.envelope_max_ue[:, 0] - fam.envelope_min_ue[:, 0]
    assert fam.envelope_min_ue[0, 0] < hopf.amplitudes_ue[0] < fam.envelope_max_ue[0, 0]
    assert width[0] < 2.0 and width[-1] > width[0]


def test_every_orbit_closes_under_direct_integration_of_the_modulation_equations(family):
    # Independent of the shooting's RK4: DOP853 from a point of each orbit returns to it after one period, and the
    # envelope over a later period is the one reported.
    theory, _, fam = family
    for k in range(len(fam.parameter)):
        system = theory.system.at("frequency_hz", float(fam.parameter[k]))
        T = float(fam.period_s[k])
        sol = solve_ivp(lambda t, x: system.rhs(x), (0.0, 5 * T), fam.x0[k], method="DOP853", rtol=1e-11,
                        atol=1e-11, dense_output=True)
        scale = np.abs(fam.x0[k]).max()
        assert np.abs(sol.sol(T) - fam.x0[k]).max() < 1e-5 * scale
        amps = system.amplitudes(sol.sol(np.linspace(4 * T, 5 * T, 600)))
        np.testing.assert_allclose(amps.max(axis=1), fam.envelope_max_ue[k], rtol=2e-3, atol=1e-3)
        np.testing.assert_allclose(amps.min(axis=1), fam.envelope_min_ue[k], rtol=2e-3, atol=1e-3)


def test_demodulated_amplitude_recovers_a_known_envelope_and_its_period():
    # u = (A + B cos(nu t)) cos(omega t + phi) + a static part + a second harmonic: the demodulated amplitude is
    # A + B cos(nu t) times the one-period moving mean's attenuation sinc(nu T / 2) of the modulation, and the
    # modulation period 2 pi / nu.
    omega, nu, A, B = 2 * math.pi * 9.1, 2 * math.pi / 3.7, 5.0, 1.5
    t = np.arange(0.0, 40.0, 0.001)
    u = (A + B * np.cos(nu * t)) * np.cos(omega * t + 0.4) + 2.0 + 0.8 * np.cos(2 * omega * t)
    centres, a = demodulated_amplitude(t, u, omega)
    window = 2 * math.pi / omega
    attenuation = math.sin(nu * window / 2) / (nu * window / 2)
    # What the one-period mean leaves: the modulation's sidebands of the carrier's image at -2 omega +/- nu leak
    # by about B nu / (2 omega) (measured 0.022 here, independent of the step), and the trapezoidal mean of the
    # non-resonant terms over a period that is no whole number of samples O((omega dt)^2 / 12), under 3.3e-3.
    np.testing.assert_allclose(a, A + B * attenuation * np.cos(nu * centres), atol=B * nu / omega + 3.3e-3)
    _, steady = demodulated_amplitude(t, A * np.cos(omega * t + 0.4) + 2.0 + 0.8 * np.cos(2 * omega * t), omega)
    np.testing.assert_allclose(steady, A, atol=3.3e-3)
    # The period from the autocorrelation of 10.8 modulation periods: to 0.5 % (the study compares periods
    # differing by several per cent); an envelope with two dips per period keeps its period.
    assert modulation_period_s(centres, a) == pytest.approx(3.7, rel=5e-3)
    two_dips = A + B * np.cos(nu * centres) + 1.2 * B * np.cos(2 * nu * centres)
    assert modulation_period_s(centres, two_dips) == pytest.approx(3.7, rel=5e-3)
    assert math.isnan(modulation_period_s(centres, np.full_like(a, A)))


def test_a_quasi_periodic_response_of_the_plant_ode_where_both_models_have_lost_the_saturated_state():
    # 8.76 Hz, beyond the first order's Hopf point (8.734 Hz) and between the ODE's Neimark-Sacker points (8.739,
    # 8.847 Hz): the saturated periodic response of the full ODE is unstable through a complex pair of Floquet
    # exponents, and the plant ODE started on the first-order modulated attractor stays bounded and modulated,
    # with the first order's largest amplitude and a modulation period within 5 % of the first order's.
    f = 8.76
    system = ModulationSystem(PLANT, CASE.with_parameter("frequency_hz", f))
    theory = trace_diagram(ModulationSystem(PLANT, CASE), "frequency_hz", (8.7, 8.8),
                           ContinuationSettings(newton_seed_values=3))
    saturated = [x for b in theory.branches for x in _crossings(b, f)
                 if abs(system.amplitudes(x)[0] - system.amplitudes(x)[1]) < 0.5 and system.amplitudes(x)[2:].min() > 1]
    x = saturated[0]
    x = newton(system.rhs, system.jacobian, x, tol=1e-11, scale=10.0)
    hb = HarmonicBalanceSystem(PLANT, CASE.with_parameter("frequency_hz", f))
    xh = newton(hb.rhs, hb.jacobian, hb.from_modulation(x), tol=1e-10, scale=10.0)
    exps = hb.stability_eigenvalues(xh)
    lead = exps[np.argmax(exps.real)]
    assert lead.real > 0.0 and abs(lead.imag) > 1.0
    # The first-order attractor from the perturbed saturated state (DOP853), and a point on it.
    sol = solve_ivp(lambda t, y: system.rhs(y), (0.0, 120.0), x * 1.01, method="DOP853", rtol=1e-9, atol=1e-9,
                    dense_output=True)
    t_first = np.linspace(80.0, 120.0, 8000)
    a_first = system.amplitudes(sol.sol(t_first))[0]
    batch = CaseBatch(PLANT, [system.case])
    state = state_from_modulation(system, sol.sol(120.0))
    duration = 24.0
    tr = integrate(ModelCoefficients.from_parameters(PLANT), tuple(np.array([v]) for v in state), 0.0, duration,
                   0.0005, batch.forcing, record_every=2, feedback=batch.feedback,
                   escape_limits_ue=escape_limits_ue(PLANT, 1.25))
    assert not tr.escaped[0]
    t, a = demodulated_amplitude(tr.t_s, tr.state[:, 0, 0], 2 * math.pi * f)
    late = t > 8.0
    assert a[late].max() == pytest.approx(a_first.max(), rel=0.05)
    assert np.ptp(a[late]) > 0.5 * a[late].max()  # modulated, not a periodic response
    period = modulation_period_s(t[late], a[late])
    assert period == pytest.approx(modulation_period_s(t_first, a_first), rel=0.05), (a[late].max(), period)
