"""Control laws, filters, velocity estimators, frequency tracking, safety and power: each against an analytic result."""

import math

import numpy as np
import pytest

from tail_common.acquisition import LowPassConfig, LowPassFilter
from tail_common.parameters import load_plant_parameters
from tail_common.segments import Segment
from tail_common.signal_fits import harmonic_fit
from tail_controllers.filters import FirstOrderFilter
from tail_controllers.frequency_tracking import ZeroCrossingTracker, response_frequency_hz, tuned_frequency_rad_s
from tail_controllers.laws import (
    ANTI_WINDUP_VOLTAGE_FACTOR,
    LAWS,
    SATURATION_SEED_UE,
    ControlledTail,
    LawInput,
    make_law,
)
from tail_controllers.power import PowerMeter, instantaneous_power_w
from tail_controllers.safety import ActuatorSafety, Watchdog
from tail_controllers.settings import LAW_NAMES, SafetySettings, TrackerSettings, default_settings, with_parameters
from tail_controllers.velocity_estimation import LowPassVelocityEstimator, ObserverVelocityEstimator, target_response
from tail_model.rig import RigConfig

PLANT = load_plant_parameters()
RIG = RigConfig()
FS = 2000.0
H = 1.0 / FS
SETTINGS = default_settings("right", PLANT)
TAIL = ControlledTail(2 * math.pi * PLANT.right.natural_frequency_hz, PLANT.right.actuator_gain_ue_per_s2_v, 200.0)


def _sample(k, strain=0.0, velocity=0.0, excitation_hz=None, estimated_hz=None):
    return LawInput(k * H, H, strain, velocity, excitation_hz, estimated_hz)


def test_velocity_laws_convert_their_force_to_volts_through_the_actuator_gain():
    s = with_parameters(SETTINGS, {"linear_velocity.gain_per_s": 5.0, "cubic_velocity.gain_s_per_ue2": 1e-4})
    linear = make_law("linear_velocity", TAIL, s)
    cubic = make_law("cubic_velocity", TAIL, s)
    # force -G u' = -5 * 200 = -1000 ue/s^2 -> -10 V at K = 100; -1e-4 * 200^3 = -800 -> -8 V.
    assert linear.step(_sample(0, velocity=200.0)) == pytest.approx(-10.0)
    assert cubic.step(_sample(0, velocity=200.0)) == pytest.approx(-8.0)
    assert cubic.step(_sample(0, velocity=-200.0)) == pytest.approx(8.0)  # always against the motion
    assert linear.step(_sample(0, velocity=-200.0)) == pytest.approx(10.0)
    half_k = ControlledTail(TAIL.natural_frequency_rad_s, 50.0, 200.0)
    assert make_law("cubic_velocity", half_k, s).step(_sample(0, velocity=200.0)) == pytest.approx(-16.0)
    assert make_law("zero", TAIL, s).step(_sample(0, velocity=200.0)) == 0.0
    assert tuple(LAWS) == LAW_NAMES  # every name the parameter accepts is a law


@pytest.mark.parametrize("drive_hz", [5.0, 9.0, 9.135, 14.0])
def test_ppf_filter_follows_its_analytic_frequency_response(drive_hz):
    s = with_parameters(SETTINGS, {"ppf.tuning": "fixed", "ppf.frequency_hz": 9.135, "ppf.damping_ratio": 0.2,
                                   "ppf.gain": 0.5})
    law = make_law("ppf", TAIL, s)
    w, wd = 2 * math.pi * 9.135, 2 * math.pi * drive_hz
    n = int(4.0 * FS)  # the filter's transients decay at zeta w = 11.5 1/s
    t = np.arange(n) * H
    u = 3.0 * np.sin(wd * t)
    volts = np.array([law.step(_sample(k, strain=u[k])) for k in range(n)])
    last = t > 3.0
    expected = w * w / (w * w - wd * wd + 2j * 0.2 * w * wd)
    fit_u = harmonic_fit(t[last], u[last], drive_hz)
    fit_v = harmonic_fit(t[last], volts[last], drive_hz)
    # V = G w_i^2 u_f / K and u_f = H(jw) u, up to the filter's linear interpolation of its sampled
    # input (relative error <= (w h)^2 / 8; RK4's own error is ~1e-11).
    k_volts = 0.5 * TAIL.natural_frequency_rad_s ** 2 / TAIL.actuator_gain_ue_per_s2_v
    interpolation = (wd * H) ** 2 / 8
    assert fit_v.amplitude / (k_volts * fit_u.amplitude) == pytest.approx(abs(expected), rel=2 * interpolation)
    phase = fit_v.phase_rad - fit_u.phase_rad
    assert math.remainder(phase - np.angle(expected), 2 * math.pi) == pytest.approx(0.0, abs=2 * interpolation)


def _saturation_run(tail_amplitude, seconds=6.0, zeta=0.2, gain=0.1):
    s = with_parameters(SETTINGS, {"saturation.tuning": "fixed", "saturation.frequency_hz": 4.5,
                                   "saturation.damping_ratio": zeta, "saturation.gain": gain})
    law = make_law("saturation", TAIL, s)
    w = 2 * math.pi * 4.5
    volts = [law.step(_sample(k, strain=tail_amplitude * math.cos(2 * w * k * H))) for k in range(int(seconds * FS))]
    x, xd = law.filter_state
    return math.hypot(x, xd / w), np.array(volts)


def test_saturation_filter_starts_only_when_the_tail_exceeds_zeta_wf():
    # First-order averaging of the Mathieu filter pumped at 2 w_f: it grows iff a > zeta w_f (laws docstring).
    threshold = 0.2 * 2 * math.pi * 4.5
    below, _ = _saturation_run(0.8 * threshold)
    above, _ = _saturation_run(1.3 * threshold)
    assert below < 1.1 * SATURATION_SEED_UE  # held at the seed floor
    assert above > 1e3 * SATURATION_SEED_UE  # growth rate 0.3 zeta w_f = 1.7 1/s


def test_saturation_filter_is_held_at_its_anti_windup_rail():
    amplitude, volts = _saturation_run(10 * 0.2 * 2 * math.pi * 4.5, seconds=2.0, gain=0.1)
    # Rail: the filter amplitude at which 4 G w_i u_f^2 / K would be twice the voltage limit.
    rail = math.sqrt(ANTI_WINDUP_VOLTAGE_FACTOR * TAIL.voltage_limit_v * TAIL.actuator_gain_ue_per_s2_v
                     / (4 * 0.1 * TAIL.natural_frequency_rad_s))
    assert amplitude == pytest.approx(rail, rel=1e-9)
    assert volts.min() >= 0.0  # V = 4 G w_i u_f^2 / K: a DC-offset drive
    assert volts.max() <= ANTI_WINDUP_VOLTAGE_FACTOR * TAIL.voltage_limit_v * (1 + 1e-12)


def _sensor_chain(strain):
    lp = LowPassFilter(LowPassConfig(), FS)
    lp.reset(strain[0])
    return np.array([lp(x) for x in strain])


@pytest.mark.parametrize("method", ["lowpass", "observer"])
def test_velocity_estimators_are_exact_in_gain_and_phase_at_the_design_frequency(method):
    v = SETTINGS.velocity
    est = (LowPassVelocityEstimator(v, RIG) if method == "lowpass"
           else ObserverVelocityEstimator(v, RIG, TAIL.actuator_gain_ue_per_s2_v))
    f = v.design_frequency_hz
    ratio = est.frequency_response(f) / target_response(f, RIG)
    assert abs(ratio - 1.0) < 1e-9
    # Independently, in the time domain: true strain -> the rig's acquisition filter -> estimator;
    # the estimate must be the true strain rate half a sample ahead.
    n = int(8.0 * FS)  # the low-pass estimator's slowest pole is the 0.5 Hz DC block
    t = np.arange(n) * H
    w = 2 * math.pi * f
    measured = _sensor_chain(20.0 * np.sin(w * t))
    est.reset(measured[0])
    estimate = np.array([est.update(x, 0.0) for x in measured])
    true_rate = 20.0 * w * np.cos(w * (t + 0.5 * H))
    last = t > 6.0
    assert np.max(np.abs(estimate[last] - true_rate[last])) < 2e-3 * 20.0 * w


def test_observer_tracks_the_true_derivative_closer_than_the_lowpass_estimate_off_the_design_frequency():
    v = SETTINGS.velocity
    lowpass = LowPassVelocityEstimator(v, RIG)
    observer = ObserverVelocityEstimator(v, RIG, TAIL.actuator_gain_ue_per_s2_v)
    f = np.array([7.0, 8.0, 8.5, 10.0, 10.5, 11.0])
    target = target_response(f, RIG)
    lp_error = np.abs(lowpass.frequency_response(f) / target - 1.0)
    obs_error = np.abs(observer.frequency_response(f) / target - 1.0)
    assert np.all(obs_error < lp_error)
    # The low-pass estimate integrates: its gain error grows like (f_design / f)^2 - 1.
    gain = np.abs(lowpass.frequency_response(f) / target)
    assert gain[0] == pytest.approx((v.design_frequency_hz / 7.0) ** 2, rel=0.1)


def test_first_order_filters_have_the_bilinear_response_at_their_corner():
    lp = FirstOrderFilter("low", 10.0, FS)
    hp = FirstOrderFilter("high", 10.0, FS)
    # Pre-warped at the corner: exactly -3 dB, -45 / +45 degrees there.
    assert abs(lp.frequency_response(10.0)) == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    assert np.angle(lp.frequency_response(10.0)) == pytest.approx(-math.pi / 4, abs=1e-12)
    assert np.angle(hp.frequency_response(10.0)) == pytest.approx(math.pi / 4, abs=1e-12)
    hp.reset(5.0)
    assert hp(5.0) == 0.0


def test_zero_crossing_tracker_locks_on_the_response_frequency_and_unlocks_when_it_dies():
    tracker = ZeroCrossingTracker(TrackerSettings(), FS)
    rng = np.random.default_rng(3)
    n = int(3.0 * FS)
    t = np.arange(n) * H
    strain = 4.0 * np.sin(2 * math.pi * 9.07 * t + 0.3) + 0.2 * rng.standard_normal(n) + 2.0  # offset, noise
    tracker.reset(strain[0])
    estimates = [tracker.update(ti, x) for ti, x in zip(t, strain)]
    assert estimates[int(0.5 * FS)] is None  # needs 8 periods (0.9 s) to lock
    assert estimates[-1] == pytest.approx(9.07, abs=0.005)
    quiet = [tracker.update(t[-1] + (k + 1) * H, 2.0 + 0.2 * rng.standard_normal()) for k in range(int(0.5 * FS))]
    assert quiet[-1] is None  # unlocked within three periods of the last crossing
    fast = ZeroCrossingTracker(TrackerSettings(), FS)
    assert all(fast.update(k * H, 4.0 * math.sin(2 * math.pi * 45.0 * k * H)) is None for k in range(int(FS)))


def _segment(output, waveform="sine", amplitude=1.0):
    return Segment(index=0, start_ns=0, end_ns=-1, output=output, waveform=waveform, amplitude_g=amplitude,
                   frequency_hz=18.2)


def test_response_frequency_and_absorber_tuning():
    assert response_frequency_hz(_segment("exciter")) == 18.2  # primary resonance: the tail answers at W
    assert response_frequency_hz(_segment("shaker")) == 9.1  # principal parametric resonance: at W / 2
    assert response_frequency_hz(_segment("shaker", "zero")) is None
    assert response_frequency_hz(_segment("shaker", amplitude=0.0)) is None
    ppf = with_parameters(SETTINGS, {"ppf.frequency_hz": 9.0}).ppf
    assert tuned_frequency_rad_s(ppf, 1.0, 9.3, None) == pytest.approx(2 * math.pi * 9.3)  # excitation tuning
    assert tuned_frequency_rad_s(ppf, 1.0, None, 9.2) == pytest.approx(2 * math.pi * 9.0)  # falls back to fixed
    sat = with_parameters(SETTINGS, {"saturation.tuning": "estimated", "saturation.detuning_rad_s": -2.0}).saturation
    assert tuned_frequency_rad_s(sat, 0.5, 9.3, 9.2) == pytest.approx(math.pi * 9.2 - 2.0)  # half, detuned


def test_safety_clips_amplitude_and_slew_and_counts_what_it_did():
    safety = ActuatorSafety(SafetySettings(voltage_limit_v=100.0, slew_limit_v_per_s=1e5))
    step = 1e5 * H  # 50 V per sample
    assert safety.limit(30.0, H) == 30.0
    assert safety.limit(500.0, H) == 80.0  # slew-limited from 30 V
    assert safety.limit(500.0, H) == 100.0  # then the amplitude limit
    assert safety.limit(float("nan"), H) == 100.0 - step  # NaN from a law is 0 V, reached at the slew rate
    assert safety.limit(-1e9, H) == 0.0
    assert safety.amplitude_limit_hits == 3 and safety.slew_limit_hits == 3 and safety.invalid_commands == 1
    assert safety.saturation_time_s == pytest.approx(3 * H)
    assert [safety.strain_is_valid(x) for x in (12.0, -1999.0, 2001.0, math.nan, math.inf)] == [
        True, True, False, False, False]
    assert safety.invalid_samples == 3
    # A gap in the stamps (5 samples) does not widen the slew step: one command acts for one sample.
    assert safety.limit(200.0, 5 * H, H) == step
    # The watchdog's way down is slew-limited too: 100 V -> 50 -> 0, never past 0 V.
    safety.limit(100.0, H)
    safety.trip()
    assert safety.watchdog_trips == 1 and safety.voltage_v == 100.0  # (no jump at the trip itself)
    assert [safety.ramp_to_zero(H) for _ in range(3)] == [50.0, 0.0, 0.0]
    assert safety.limit(200.0, H) == step  # the law resumes from where the ramp got


def _checks(dog, start_s, end_s, period_s=0.05):
    """Check the watchdog every ``period_s`` from ``start_s``; the first time it expired, or None."""
    for i in range(int(round((end_s - start_s) / period_s)) + 1):
        t = round(start_s + i * period_s, 9)
        if dog.expired(t):
            return t
    return None


def test_watchdog_expires_once_per_silence():
    dog = Watchdog(0.5)
    assert not dog.expired(100.0)  # nothing to protect before the first sample
    dog.feed(1.0)
    assert _checks(dog, 1.05, 3.0) == pytest.approx(1.5)
    assert _checks(dog, 1.55, 3.0) is None  # once per silence
    dog.feed(3.0)
    assert not dog.tripped and _checks(dog, 3.05, 4.0) == pytest.approx(3.5)


def test_a_stall_of_the_watchdogs_own_process_is_not_silence():
    # Checked every 50 ms, then the process stalls for 3 s (no check runs): the first check after the
    # stall counts only max_check_gap_s (0.25 s) of it, so the samples queued behind the check are taken
    # before the watchdog could trip; a real silence still trips it, 0.25 s later than a timely one.
    dog = Watchdog(0.5, max_check_gap_s=0.25)
    dog.feed(0.0)
    assert _checks(dog, 0.05, 0.2) is None
    assert not dog.expired(3.2) and dog.stalls == 1 and dog.longest_stall_s == pytest.approx(3.0)
    dog.feed(3.21)  # the queued samples arrive
    assert not dog.tripped
    assert _checks(dog, 3.26, 5.0) == pytest.approx(3.71)
    # Stalled at every check (each 1 s late): it still trips, after timeout / max_check_gap_s checks.
    dog = Watchdog(0.5, max_check_gap_s=0.25)
    dog.feed(0.0)
    assert [dog.expired(t) for t in (1.0, 2.0)] == [False, True]


def test_power_meter_is_the_capacitor_energy_rate_and_its_window_statistics_are_exact():
    rng = np.random.default_rng(1)
    c = 2e-7
    v = np.cumsum(rng.normal(0.0, 2.0, 3000))
    t = np.arange(3000) * H
    meter = PowerMeter(c, 0.25, H)
    p = np.array([meter.update(x, H) for x in v])
    assert np.allclose(p, instantaneous_power_w(t, v, c), rtol=1e-12, atol=0.0)
    # Sum of P dt is the energy C V^2 / 2 now stored (the patch started at 0 V).
    assert np.sum(p) * H == pytest.approx(0.5 * c * v[-1] ** 2, rel=1e-9)
    window = np.abs(p[-500:])
    assert meter.mean_abs_power_w == pytest.approx(window.mean(), rel=1e-9)
    assert meter.peak_power_w == window.max()
