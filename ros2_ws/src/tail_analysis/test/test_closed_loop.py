"""Closed loop, ROS-free: the full two-tail ODE with the discrete laws, against the dissertation's claims.

The scenarios are :mod:`tail_analysis.closed_loop_scenarios` (``s``), shared with scripts/controller_study.py.

Every run is tail_model.simulation.simulate with the controller cores the
nodes run (tail_controllers.core.make_controllers), measured strain with noise,
the 100 Hz acquisition filter and the default (observer) velocity estimate.
Amplitudes are least-squares fits at the response frequency (response.harmonic_fit).
Dwell times are chosen from the closed loops' own decay rates (given beside each).
"""

import math

import numpy as np
import pytest

from tail_analysis import closed_loop_scenarios as s
from tail_common.acquisition import BridgeConfig, LowPassConfig
from tail_common.signal_fits import harmonic_fit, steady_state
from tail_controllers.power import instantaneous_power_w
from tail_excitation.programs import (
    ControllerEvent,
    ExcitationProgram,
    PluckEvent,
    QuietStep,
    SineStep,
)
from tail_model.rig import RigConfig

# -- parametric resonance: cubic vs linear velocity feedback (chs. 3, 5) ----------------------------------------


def test_parametric_resonance_cubic_feedback_on_both_tails_brings_both_below_five_percent_of_open_loop():
    open_loop = s.open_loop_parametric()
    for i in range(2):
        assert steady_state(open_loop.t_s, open_loop.strain_ue[:, i], 9.0, window_s=2.0, tolerance=0.01).settled
    a_open = s.amplitudes(open_loop, 12.0, 14.0, 9.0)
    assert a_open[0] > 100.0 and a_open[1] > 300.0  # the large response (about 150 and 460 ue)
    closed, _ = s.run(s.parametric(), 6.0, {"law": "cubic_velocity", "cubic_velocity.gain_s_per_ue2": s.CUBIC_GAIN})
    a_closed = s.amplitudes(closed, 4.0, 6.0, 9.0)  # settled within ~2.5 s (see the transient test)
    assert np.all(a_closed < 0.05 * a_open), (a_closed, a_open)
    assert np.all(a_closed > 1.0)  # cubic feedback limits the response; the trivial one stays unstable
    assert np.abs(closed.voltage_v).max() < 200.0  # inside the actuator's authority


def test_raising_the_cubic_gain_shortens_the_transient():
    # A 1 ue pluck grows (the trivial response is unstable at 3 g) until the cubic damping holds it:
    # a higher gain holds it lower, sooner. 5 s: every run has settled by 3 s.
    times = []
    for gain in (0.25 * s.CUBIC_GAIN, s.CUBIC_GAIN, 4.0 * s.CUBIC_GAIN):
        result, _ = s.run(s.parametric(pluck_ue=1.0), 5.0, {"law": "cubic_velocity",
                                                            "cubic_velocity.gain_s_per_ue2": gain})
        times.append([s.settling_time_s(result.t_s, result.strain_ue[:, i], 9.0) for i in range(2)])
    times = np.array(times)  # (gain, tail)
    assert np.all(np.diff(times, axis=0) < -0.05), times  # strictly shorter, by more than the 28 ms resolution


def test_cubic_feedback_switched_on_at_the_established_response_saturates_and_cannot_suppress_it():
    # The actuators' authority (K = 100 ue/(s^2 V) at 200 V) suppresses the response from the start
    # (above), not once it is large: the parametric pumping then exceeds what the saturated PZTs remove.
    program = ExcitationProgram(output="shaker", steps=(SineStep(3.0, 18.0, 0.0, 0.0),),
                                events=(PluckEvent(0.5, "right", 5.0), ControllerEvent(10.0, "both", True)))
    result, cores = s.run(program, 14.0, {"law": "cubic_velocity", "enabled": False})
    before, after = s.amplitudes(result, 8.0, 10.0, 9.0), s.amplitudes(result, 12.0, 14.0, 9.0)
    assert np.all(result.voltage_v[result.t_s < 10.0] == 0.0)  # off until the event
    assert np.all(after > 0.8 * before), (before, after)
    assert all(c.safety.saturation_time_s > 2.0 and c.applied_events == 1 for c in cores.values())


def test_linear_velocity_feedback_only_raises_the_parametric_threshold():
    linear = {"law": "linear_velocity", "linear_velocity.gain_per_s": s.LINEAR_GAIN}
    open_threshold = s.floquet_threshold_g(0.0)
    closed_threshold = s.floquet_threshold_g(s.LINEAR_GAIN / 2)
    assert closed_threshold > 4 * open_threshold  # 0.51 g -> 2.7 g
    # The discrete law (estimated velocity) moves the threshold where the ideal one does:
    assert s.growth(1.15 * open_threshold, linear) < 0.5  # where the open loop grows, it now decays
    assert s.growth(0.85 * closed_threshold, linear) < 0.7
    assert s.growth(1.15 * closed_threshold, linear) > 1.5
    # ...and above the new threshold the response is as large as without control: linear damping
    # cannot limit a parametric response. 30 ue plucks on both tails reach it within 6 s.
    result, _ = s.run(s.parametric(3.0, pluck_ue=30.0, both=True), 8.0, linear)
    a_linear = s.amplitudes(result, 6.0, 8.0, 9.0)
    a_open = s.amplitudes(s.open_loop_parametric(), 12.0, 14.0, 9.0)
    assert np.all(a_linear > 0.5 * a_open), (a_linear, a_open)
    cubic, _ = s.run(s.parametric(3.0, pluck_ue=30.0, both=True), 4.0,
                     {"law": "cubic_velocity", "cubic_velocity.gain_s_per_ue2": s.CUBIC_GAIN})
    assert np.all(s.amplitudes(cubic, 3.0, 4.0, 9.0) < 0.05 * a_open)


# -- primary resonance: linear velocity feedback (ch. 5) ---------------------------------------------------------

def test_primary_resonance_linear_feedback_at_increasing_gains_reduces_both_tails_and_removes_the_jump():
    # 1 g exciter near the right tail's frequency: the softening right tail jumps (8.5-9.3 Hz, 0.2 Hz steps).
    # Open loop: 6 s settle (the lightly damped branches); closed loop: G/2 >= 2.5 1/s, 2 s settle.
    program = s.sweep(6.0, 1.0)
    open_loop = s.sweep_amplitudes(program, s.run(program, program.duration_s)[0])
    assert s.jump(open_loop, 0) > 0.5  # up: ~33 ue, down: ~117 ue at 8.7 Hz
    peaks = [np.max(list(open_loop.values()), axis=0)]
    program = s.sweep(2.0, 0.5)
    for gain in (5.0, 11.0, 17.0, 23.0):  # the dissertation's G_3,4 (Fig 5.2), in 1/s
        result, _ = s.run(program, program.duration_s, {"law": "linear_velocity", "linear_velocity.gain_per_s": gain})
        closed = s.sweep_amplitudes(program, result)
        assert s.jump(closed, 0) < 0.02 and s.jump(closed, 1) < 0.02, gain
        peaks.append(np.max(list(closed.values()), axis=0))
    peaks = np.array(peaks)  # (gain, tail): resonance amplitude of each tail
    assert np.all(np.diff(peaks, axis=0) < 0), peaks


# -- velocity estimation: the dissertation's low-pass against the observer -------------------------------------

@pytest.mark.parametrize("scenario", ["hammer", "off_design"])
def test_observer_velocity_gives_a_closed_loop_nearer_ideal_velocity_feedback_than_the_lowpass(scenario):
    comparison = s.estimator_comparison(scenario)
    (lp_deviation, lp_error), (obs_deviation, obs_error) = comparison["lowpass"], comparison["observer"]
    assert np.all(obs_deviation < 0.7 * lp_deviation), comparison
    assert obs_error < 0.6 * lp_error, comparison


# -- positive position feedback (ch. 6) --------------------------------------------------------------------------

def test_ppf_tuned_to_the_excitation_reduces_the_resonance_tenfold_and_damping_and_detuning_degrade_it():
    a_open = s.open_loop_primary(0.33)
    assert np.all(a_open > 40.0)
    tuned, result, _ = s.ppf()  # defaults: G = 0.1, zeta = 0.1, tuned to the generator's frequency
    assert np.all(tuned < a_open / 10.0), (tuned, a_open)
    assert np.abs(result.voltage_v).max() < 200.0
    by_damping = [s.ppf(damping_ratio=z)[0] for z in (0.05, 0.2)]
    assert np.all(by_damping[0] < tuned) and np.all(tuned < by_damping[1])  # higher damping, higher response
    for detuning in (-2.0, 2.0):  # rad/s: +8 % and +4 % here (the filter's half-bandwidth is zeta W = 5.7 rad/s)
        detuned = s.ppf(detuning_rad_s=detuning)[0]
        assert np.all(detuned > 1.02 * tuned), (detuning, detuned, tuned)
    # Tuned from the strain itself (the tracker locks within ~1 s) instead of the generator:
    estimated, _, cores = s.ppf(seconds=5.0, tuning="estimated")
    assert np.all(estimated < a_open / 10.0)
    assert cores["right"].law.filter_frequency_hz == pytest.approx(s.PRIMARY_HZ, abs=0.02)


def test_ppf_above_its_gain_threshold_diverges_and_the_safety_layer_keeps_the_voltage_in_its_limits():
    # Static stiffness of both tails with their filters at u_f = u: [[w1^2 + k - G w1^2, -k], [-k, w2^2 + k - G w2^2]].
    w1, w2 = (2 * math.pi * s.PLANT.tail(t).natural_frequency_hz for t in ("right", "left"))
    k = s.PLANT.coupling_per_s2

    def softest(g):
        return np.linalg.eigvalsh([[w1 * w1 + k - g * w1 * w1, -k], [-k, w2 * w2 + k - g * w2 * w2]])[0]

    lo, hi = 0.0, 2.0  # bisect the gain at which the stiffness stops being positive definite
    for _ in range(60):
        lo, hi = (0.5 * (lo + hi), hi) if softest(0.5 * (lo + hi)) > 0 else (lo, 0.5 * (lo + hi))
    threshold = hi
    assert threshold == pytest.approx(1.0, abs=1e-9)  # G = 1: only the coupling's rigid mode is left
    program = ExcitationProgram(output="shaker", steps=(QuietStep(0.0),), events=(PluckEvent(0.1, "right", 5.0),))
    fixed = {"law": "ppf", "ppf.tuning": "fixed"}
    stable, _ = s.run(program, 4.0, {**fixed, "ppf.gain": 0.9 * threshold})
    unstable, cores = s.run(program, 4.0, {**fixed, "ppf.gain": 1.1 * threshold})
    assert np.abs(stable.strain_ue[stable.t_s > 3.0]).max() < 1.0  # the pluck has died away
    assert np.abs(unstable.strain_ue[unstable.t_s > 3.0]).mean() > 3.0  # driven away, held by the limits
    limit = cores["right"].setup.safety.voltage_limit_v
    slew = cores["right"].setup.safety.slew_limit_v_per_s
    v = unstable.voltage_v
    assert np.abs(v).max() == limit  # the law wanted more
    assert np.abs(np.diff(np.vstack([[0.0, 0.0], v]), axis=0)).max() <= slew / s.RIG.sample_rate_hz * (1 + 1e-12)
    assert all(c.safety.saturation_time_s > 1.0 for c in cores.values())


# -- saturation absorber (ch. 7) ---------------------------------------------------------------------------------

def test_saturation_absorber_tuned_to_half_the_frequency_holds_the_tail_amplitude_while_the_forcing_doubles():
    zeta = 0.2
    w_f = math.pi * s.PRIMARY_HZ  # half the response frequency, from the generator
    saturation_level = zeta * w_f  # tail amplitude at which the filter starts (laws docstring): 5.7 ue
    held = []
    for amplitude_g in (0.2, 0.4):  # open loop ~40 and ~80 ue: far above the saturation level
        a_open = s.open_loop_primary(amplitude_g)
        assert np.all(a_open > 5 * saturation_level)
        result, _ = s.run(s.primary(amplitude_g), 8.0, {"law": "saturation", "saturation.damping_ratio": zeta})
        held.append(s.amplitudes(result, 6.0, 8.0, s.PRIMARY_HZ))  # settled after ~4 s
        assert np.abs(result.voltage_v[result.t_s > 6.0]).max() < 200.0  # (the start-up transient may touch it)
    held = np.array(held)
    assert np.all(np.abs(held[1] / held[0] - 1.0) < 0.10), held  # F doubled, the tails did not move
    assert np.allclose(held, saturation_level, rtol=0.15), held  # at the first-order saturation amplitude
    # Without the absorber the tails do move (less than twice: quadratic damping grows with amplitude).
    assert np.all(s.open_loop_primary(0.4) > 1.25 * s.open_loop_primary(0.2))


# -- actuator power (section 5.4) --------------------------------------------------------------------------------

def test_power_of_linear_and_cubic_feedback_on_the_single_oscillator_matches_eq_5_39_and_cubic_needs_more():
    # u'' + u + 2 mu u' = F cos t - T (w = 1 rad/s): K = 0.1 (closed-loop / open-loop amplitude), mu = 0.01,
    # F = 0.1. Re-derived from the modulation equations (5.29)-(5.35): a = K F / (2 mu) = 0.5 with
    # linear G = (1/K - 1) 2 mu = 0.18 or cubic G = 32 mu^3 (1 - K) / (3 K^3 F^2) = 0.96 (the OCR's
    # 64 is a factor 2 off), V = T (unit actuator gain), and with u = a cos(th):
    #   P_linear = C G^2 a^2 sin(2 th) / 2,  P_cubic = 3 C G^2 a^6 (5 sin 2th - 4 sin 4th + sin 6th) / 32.
    mu, k_ratio, force = 0.01, 0.1, 0.1
    f_hz = 1.0 / (2 * math.pi)
    tail = {"natural_frequency_hz": f_hz, "linear_damping_per_s": mu, "quadratic_damping_per_ue": 0.0,
            "cubic_stiffness_per_s2_ue2": 0.0, "parametric_gain_per_s2_g": 0.0, "actuator_gain_ue_per_s2_v": 1.0}
    plant = s.PLANT.replace(right=dict(tail), left=dict(tail), coupling_per_s2=0.0, exciter_force_ue_per_s2_per_g=1.0)
    rig = RigConfig(sample_rate_hz=100.0, clamped_tail="left", strain_gage=BridgeConfig(noise_rms_v=0.0),
                    acquisition_filter=LowPassConfig(order=0), accelerometer_noise_rms_g=0.0)
    program = ExcitationProgram(output="exciter", tail_gain=(1.0, 0.0),
                                steps=(SineStep(force, f_hz, 0.0, 0.0),))
    capacitance = 2e-7
    gains = {"linear_velocity": (1 / k_ratio - 1) * 2 * mu,
             "cubic_velocity": 32 * mu ** 3 * (1 - k_ratio) / (3 * k_ratio ** 3 * force ** 2)}
    peak, mean = {}, {}
    for law, gain in gains.items():
        name = "linear_velocity.gain_per_s" if law == "linear_velocity" else "cubic_velocity.gain_s_per_ue2"
        # The slowest closed loop (cubic) approaches its amplitude at ~mu + 3/8 G a^2 = 0.1 1/s: 150 s.
        # The observer's bandwidth is scaled to this 0.16 Hz oscillator (100 Hz sampling).
        result, cores = s.run(program, 150.0, {"law": law, name: gain, "velocity.observer_bandwidth_hz": 5.0},
                              plant=plant, rig=rig, setup={"power.capacitance_f": capacitance})
        t, u = result.t_s, result.state[:, 0]
        p = cores["right"].power.power_w  # the meter's last value; the series is recomputed below
        last = t > 150.0 - 4 * math.pi
        fit = harmonic_fit(t[last], u[last], f_hz)
        assert fit.amplitude == pytest.approx(k_ratio * force / (2 * mu), rel=0.06)  # the design amplitude
        power = instantaneous_power_w(t, result.voltage_v[:, 0], capacitance)
        assert power[-1] == pytest.approx(p, rel=1e-12)
        # P_k is V C dV/dt at the middle of [t_k-1, t_k]; the command answering u(t_k) is V(t_k).
        th = 2 * math.pi * f_hz * (t - 0.5 / rig.sample_rate_hz) + fit.phase_rad
        a = fit.amplitude
        if law == "linear_velocity":
            expected = capacitance * gain ** 2 * a ** 2 * np.sin(2 * th) / 2
        else:
            expected = 3 * capacitance * gain ** 2 * a ** 6 * (5 * np.sin(2 * th) - 4 * np.sin(4 * th)
                                                               + np.sin(6 * th)) / 32
        # Eq 5.39 assumes a single-tone response: compare its harmonics of the power (2, 4, 6 x the
        # response frequency) and the phase of the leading one. The cubic loop's response carries a
        # 0.7 % third harmonic (2 % of u'), which turns the power's harmonics (0.08 rad at 2 th even
        # with the true velocity), and its velocity estimate is 1-2 % low: a few % in P ~ u'^6.
        for n in ((2,) if law == "linear_velocity" else (2, 4, 6)):
            sim = harmonic_fit(t[last], power[last], n * f_hz)
            ref = harmonic_fit(t[last], expected[last], n * f_hz)
            assert sim.amplitude == pytest.approx(ref.amplitude, rel=0.08), (law, n)
            if n == 2:
                assert abs(math.remainder(sim.phase_rad - ref.phase_rad, 2 * math.pi)) < 0.12, law
        if law == "linear_velocity":  # a pure sin(2 th): the whole waveform
            error = np.sqrt(np.mean((power[last] - expected[last]) ** 2) / np.mean(expected[last] ** 2))
            assert error < 0.03, error
        assert np.abs(power[last]).max() == pytest.approx(np.abs(expected[last]).max(), rel=0.08)
        peak[law] = np.abs(power[last]).max()
        mean[law] = np.abs(power[last]).mean()
    assert peak["cubic_velocity"] > 2.0 * peak["linear_velocity"]  # eq 5.39: 0.0112 C vs 0.0041 C
    assert mean["cubic_velocity"] > 1.5 * mean["linear_velocity"]
