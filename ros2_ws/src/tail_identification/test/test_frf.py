"""Impact-hammer FRFs (tail_identification.frf) against the analytic receptance of a linear clamped tail."""

import math

import numpy as np
import pytest

from tail_common.acquisition import BridgeConfig
from tail_common.errors import ConfigError
from tail_excitation.programs import ExcitationProgram, PluckEvent, QuietStep
from tail_identification.frf import detect_hits, impact_frf
from tail_identification.testing import DEFAULT, hammer_program, linear, run

BAND = (8.0, 10.5)
PEAK = 45600.0  # ue/s^2 over 10 ms: about 5 ue of response, 70 x the filtered noise
RECORD_S = 6.0
SERIES = {"interval_s": 6.5, "tail_s": 6.5}


def _receptance(params, tail, frequency_hz, window_decay):
    """The windowed FRF of a linear clamped tail, H(s + 1/tau) = 1 / ((s+d)^2 + 2 mu (s+d) + W^2)."""
    s = 2j * math.pi * frequency_hz + window_decay
    W = 2 * math.pi * params.clamped_frequency_hz(tail)
    return 1.0 / (s * s + 2 * params.tail(tail).linear_damping_per_s * s + W * W)


@pytest.fixture(scope="module")
def linear_series():
    params = linear(DEFAULT, "right")
    return params, run(params, hammer_program("right", PEAK, count=3, **SERIES), clamped="left")


def _frf(result, **options):
    return impact_frf(result.t_s, result.excitation_force_ue_per_s2[:, 0], result.strain("right"), record_s=RECORD_S,
                      band_hz=BAND, window_end_fraction=1e-4, **options)


def test_averaged_h1_is_the_analytic_windowed_receptance(linear_series):
    params, result = linear_series
    frf = _frf(result)
    assert frf.n_averages == 3 and all(h.accepted for h in frf.hits)
    expected = _receptance(params, "right", frf.frequency_hz, frf.window_decay_per_s)
    # Unit modal mass: the FRF's scale is absolute. The force is sampled before the (digital) acquisition
    # filter, which loses 0.2 % of a 20-sample pulse's area; noise adds less.
    assert np.max(np.abs(frf.h1[:, 0] / expected - 1.0)) < 0.01
    assert frf.window_decay_per_s == pytest.approx(math.log(1e4) / RECORD_S)
    assert np.min(frf.coherence) > 0.99


def test_coherence_drops_where_response_noise_dominates_and_h2_exceeds_h1():
    # Small hits (0.5 ue) under strong response noise (10 mV = 1.9 ue before the filter): near the resonance the
    # response dominates (coherence ~ 1, H1 = the receptance); at the band's low edge the noise does.
    params = linear(DEFAULT, "right")
    noisy = run(params, hammer_program("right", PEAK / 10, count=4, **SERIES), clamped="left",
                strain_gage=BridgeConfig(noise_rms_v=0.01))
    frf = _frf(noisy, max_ringing_fraction=1.0)
    expected = _receptance(params, "right", frf.frequency_hz, frf.window_decay_per_s)
    near = np.abs(frf.frequency_hz - params.clamped_frequency_hz("right")) < 0.1
    edge = frf.frequency_hz < 8.3
    assert np.min(frf.coherence[near, 0]) > 0.9
    assert np.median(frf.coherence[edge, 0]) < 0.5
    # Random error of H1 (Bendat & Piersol): sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_averages)).
    coherence = frf.coherence[near, 0]
    random_error = np.sqrt(1.0 - coherence) / np.sqrt(coherence * 2 * frf.n_averages)
    assert np.all(np.abs(frf.h1[near, 0] / expected[near] - 1.0) < 3.0 * random_error)
    assert np.all(np.abs(frf.h2) >= np.abs(frf.h1) * (1 - 1e-12))  # gamma^2 = H1 / H2 <= 1


def test_double_hits_are_rejected_and_the_clean_hits_still_give_the_receptance():
    params = linear(DEFAULT, "right")
    clean = hammer_program("right", PEAK, count=2, first_s=0.5, **SERIES)
    doubled = hammer_program("right", PEAK, count=2, first_s=13.5, double_hit_delay_s=0.04, **SERIES)
    program = ExcitationProgram(output="exciter", steps=(QuietStep(26.5),),
                                events=clean.events + doubled.events + (PluckEvent(13.0, "right", 0.0),))
    result = run(params, program, clamped="left")
    frf = _frf(result)
    rejected = [h for h in frf.hits if not h.accepted]
    assert [round(h.onset_s) for h in rejected] == [14, 20]
    assert all(h.reason.startswith("double hit: a second pulse of 50 %") for h in rejected)
    assert frf.n_averages == 2
    # Rejection leaves exactly the clean hits: the FRF equals that of a run with only them
    # (same seed, so the same noise in their records). Its accuracy against the analytic
    # receptance is test_averaged_h1_is_the_analytic_windowed_receptance's business.
    clean_only = _frf(run(params, clean, clamped="left"))
    common, mine, theirs = np.intersect1d(np.round(frf.frequency_hz, 9), np.round(clean_only.frequency_hz, 9),
                                          return_indices=True)
    assert len(common) > 0.9 * len(frf.frequency_hz)
    np.testing.assert_allclose(frf.h1[mine], clean_only.h1[theirs], rtol=1e-9, atol=0.0)

    only_doubles = run(params, hammer_program("right", PEAK, count=2, double_hit_delay_s=0.04, **SERIES),
                       clamped="left")
    with pytest.raises(ConfigError, match="no usable hammer hit: 2 found, all rejected.*double hit"):
        _frf(only_doubles)


def test_a_hit_on_the_previous_ringing_is_rejected():
    params = linear(DEFAULT, "right")
    result = run(params, hammer_program("right", PEAK, count=3, stop_tails=(), **SERIES), clamped="left")
    frf = _frf(result)
    assert [h.accepted for h in frf.hits] == [True, False, False]
    assert "still ringing" in frf.hits[1].reason


def test_clipped_response_too_short_record_and_no_hit_are_reported():
    params = linear(DEFAULT, "right")
    # A 0.02 V (3.8 ue) full scale: the 5 ue response clips.
    clipped = run(params, hammer_program("right", PEAK, count=2, **SERIES), clamped="left",
                  strain_gage=BridgeConfig(full_scale_v=0.02))
    full_scale = 0.02 * BridgeConfig().ue_per_volt
    with pytest.raises(ConfigError, match="all rejected.*clipped: the response reaches"):
        _frf(clipped, full_scale=full_scale)
    result = run(params, hammer_program("right", PEAK, count=1, tail_s=4.0), clamped="left")
    with pytest.raises(ConfigError, match="impact record is too short"):
        _frf(result)
    hits = detect_hits(result.t_s, result.excitation_force_ue_per_s2[:, 0], record_s=4.0)
    assert len(hits) == 1 and hits[0].reason.startswith("record too short")
    with pytest.raises(ConfigError, match="no hammer hit in the force channel"):
        detect_hits(result.t_s, np.zeros_like(result.t_s), record_s=1.0)
