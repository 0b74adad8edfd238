"""Frequency-response functions from impact-hammer tests: hits, windows, H1 and H2, coherence.

Every function takes ``(t_s, force, response, ...)`` like scipy.signal takes
its signals first: ``t_s`` the sample times (s, uniform), ``force`` the
measured excitation force on the tail (ue/s^2, the hammer's load cell; the
rig publishes it in ``effort[0]`` of the strain topic) and ``response`` the
measured strain (ue) of one or more channels, shape ``(n,)`` or ``(n, m)``.
An FRF is strain over force, ue / (ue/s^2) = s^2: the receptance of the
mass-normalised model, so a tail with the other clamped has
``H(w) = 1 / (W^2 - w^2 + 2 i mu w)`` with ``W^2 = w_i^2 + k``.

The procedure is the dissertation's (ch. 2.3: averaging over sequential
hits, an exponential window against leakage, a zoom around the first mode,
double hits avoided), made explicit:

* **Hits** (:func:`detect_hits`): a pulse is a run of samples whose force
  exceeds ``threshold_fraction`` of the largest force in the record; a pulse
  starting less than ``record_s`` after a hit is a rebound, and that hit is
  rejected as a double hit (it is not a single impulse, its spectrum has
  notches). A hit whose record runs past the data, whose response reaches
  the conditioner's full scale (clipped) or whose force stays high longer
  than an impact can (``max_pulse_s``) is rejected too, with its reason.
* **Windows**: the force gets a rectangular force window (zero from
  ``force_window_s`` after the onset, which removes noise between pulses);
  force and response both get the exponential window
  ``exp(-t / tau)`` from the segment start, ``tau`` chosen so that the
  window falls to ``window_end_fraction`` at the end of the record. The
  windowed FRF is ``H(s + 1/tau)``: every pole moves left by exactly
  ``1/tau`` (:attr:`ImpactFRF.window_decay_per_s`), the damping correction
  the modal estimators in :mod:`tail_identification.modal` subtract.
* **Zoom**: the segment is zero-padded to ``zoom`` times its length before
  the FFT, which samples the (smooth) windowed spectrum more finely; it adds
  no information but lets half-power points and peaks be located within a
  fraction of the 1 / record_s line spacing.
* **Ringing of the previous hit**: the tails are damped at about 0.02 % of
  critical (minutes to decay), so a hit in a series lands on the ringing of
  the ones before it unless the tail is stopped between hits (in the lab by
  hand; in a program by a pluck to 0 ue at 0 ue/s before each hit). That free
  response has the system's poles, so it cannot be told from the hit's own
  response inside the record: it biases the FRF's numerator (residues, mode
  shapes, half-power points) and lowers the coherence. A hit whose
  pre-trigger stretch (``ringing_check_s`` before the record) has an rms
  (over all response channels together) above ``max_ringing_fraction`` of
  the record's first second is rejected
  ("still ringing"); measurement noise sets the floor of that ratio, so hits
  must be well above the noise.
* **Estimators**: with the averages over accepted hits Gxx = <|X|^2>,
  Gyy = <|Y|^2>, Gxy = <conj(X) Y>: H1 = Gxy / Gxx (unbiased by response
  noise), H2 = Gyy / conj(Gxy) (unbiased by force noise), coherence
  |Gxy|^2 / (Gxx Gyy). The per-hit spectra are kept so that an estimate
  can be repeated leaving hits out (jackknife uncertainty).

The rig passes both channels through the same acquisition low-pass, so the
FRF carries no filter response.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tail_common.errors import ConfigError

__all__ = ["Hit", "ImpactFRF", "detect_hits", "exponential_window_decay_per_s", "impact_frf",
           "sample_rate_hz", "check_not_clipped", "CLIP_FRACTION"]

#: A sample at or above this fraction of the conditioner's full scale counts as clipped: the
#: conditioner saturates there and the acquisition low-pass rounds the flat top only slightly.
CLIP_FRACTION = 0.98


def sample_rate_hz(t_s: np.ndarray, what: str = "signal") -> float:
    """Sample rate of uniformly spaced ``t_s``; ConfigError naming ``what`` if not uniform or too short."""
    t_s = np.asarray(t_s, dtype=float)
    if t_s.ndim != 1 or len(t_s) < 8:
        raise ConfigError(f"{what} is too short: {t_s.size} samples; a record needs at least 8 samples")
    if not np.all(np.isfinite(t_s)):
        raise ConfigError(f"{what}: sample times contain NaN or infinity")
    dt = np.diff(t_s)
    step = float(np.median(dt))
    if not step > 0.0 or np.max(np.abs(dt - step)) > 1e-6 * step:
        raise ConfigError(f"{what}: sample times are not uniformly spaced (steps {dt.min():.6g}..{dt.max():.6g} s); "
                          "resample or pass one contiguous record")
    return 1.0 / step


def check_not_clipped(signal: np.ndarray, full_scale: float | None, what: str) -> None:
    """Raise ConfigError if ``signal`` reaches ``CLIP_FRACTION`` of ``full_scale`` (None: no check)."""
    if full_scale is None:
        return
    if not full_scale > 0.0:
        raise ConfigError(f"full scale = {full_scale!r} must be > 0 (the conditioner's clipping level)")
    peak = float(np.max(np.abs(signal)))
    if peak >= CLIP_FRACTION * full_scale:
        raise ConfigError(f"{what} is clipped: it reaches {peak:.4g} of the full scale {full_scale:.4g}; "
                          "lower the excitation or raise the conditioner's range")


def _finite_signals(t_s, force, response, what: str):
    t_s = np.asarray(t_s, dtype=float)
    force = np.asarray(force, dtype=float)
    response = np.asarray(response, dtype=float)
    if response.ndim == 1:
        response = response[:, None]
    if force.ndim != 1 or response.ndim != 2 or len(force) != len(t_s) or response.shape[0] != len(t_s):
        raise ConfigError(f"{what}: t_s {t_s.shape}, force {force.shape} and response {response.shape} must have "
                          "one row per sample (response (n,) or (n, channels))")
    fs = sample_rate_hz(t_s, what)
    for name, x in (("force", force), ("response", response)):
        if not np.all(np.isfinite(x)):
            raise ConfigError(f"{what}: the {name} channel contains NaN or infinity")
    return t_s, force, response, fs


@dataclasses.dataclass(frozen=True)
class Hit:
    """One hammer hit found in the force channel.

    ``onset_index`` is the first sample above the detection threshold,
    ``peak_force`` its largest force (ue/s^2), ``pulse_end_index`` the last
    sample of its pulse and ``last_pulse_end_index`` that of its last rebound
    (the same without one); ``reason`` is empty for an accepted hit, else why
    it was rejected.
    """

    onset_index: int
    onset_s: float
    peak_force: float
    pulse_end_index: int
    last_pulse_end_index: int
    reason: str = ""

    @property
    def accepted(self) -> bool:
        """True if the hit is used in the averages."""
        return not self.reason


def detect_hits(t_s: np.ndarray, force: np.ndarray, *, record_s: float, threshold_fraction: float = 0.05,
                max_pulse_s: float = 0.1) -> tuple[Hit, ...]:
    """Find the hammer hits in ``force`` and reject double hits; see the module docstring.

    Only the force channel is examined here (record length and rebounds);
    :func:`impact_frf` adds the checks that need the response.
    """
    t_s = np.asarray(t_s, dtype=float)
    force = np.asarray(force, dtype=float)
    fs = sample_rate_hz(t_s, "force record")
    if not 0.0 < threshold_fraction < 1.0:
        raise ConfigError(f"threshold_fraction = {threshold_fraction!r} is out of range; accepted: > 0 and < 1")
    magnitude = np.abs(force)
    largest = float(np.max(magnitude))
    if not largest > 0.0:
        raise ConfigError("no hammer hit in the force channel: it is zero throughout; record the hammer's load cell")
    above = magnitude > threshold_fraction * largest
    edges = np.diff(np.r_[0, above.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    record_n = int(round(record_s * fs))
    hits: list[Hit] = []
    rebound_of: dict[int, list[tuple[float, float]]] = {}
    for start, end in zip(starts, ends):
        peak = float(np.max(magnitude[start:end + 1]))
        if hits and start < hits[-1].onset_index + record_n:
            rebound_of.setdefault(len(hits) - 1, []).append(((start - hits[-1].onset_index) / fs, peak))
            hits[-1] = dataclasses.replace(hits[-1], last_pulse_end_index=int(end))
            continue
        hits.append(Hit(int(start), float(t_s[start]), peak, int(end), int(end)))
    out = []
    for i, hit in enumerate(hits):
        reason = ""
        if i in rebound_of:
            delay, peak = rebound_of[i][0]
            reason = (f"double hit: a second pulse of {100.0 * peak / hit.peak_force:.0f} % of the first "
                      f"{delay:.4g} s after it")
        elif (hit.pulse_end_index - hit.onset_index + 1) / fs > max_pulse_s:
            reason = (f"not an impact: the force stays above threshold for "
                      f"{(hit.pulse_end_index - hit.onset_index + 1) / fs:.3g} s (> {max_pulse_s:g} s)")
        elif hit.onset_index + record_n > len(t_s):
            reason = (f"record too short: the data end {(len(t_s) - 1 - hit.onset_index) / fs:.4g} s after the hit, "
                      f"record_s = {record_s:g} s is needed")
        out.append(dataclasses.replace(hit, reason=reason))
    return tuple(out)


def exponential_window_decay_per_s(record_s: float, window_end_fraction: float) -> float:
    """Decay rate 1/tau (1/s) of an exponential window that falls to ``window_end_fraction`` over ``record_s``."""
    if not 0.0 < window_end_fraction <= 1.0:
        raise ConfigError(f"window_end_fraction = {window_end_fraction!r} is out of range; accepted: > 0 and <= 1")
    return math.log(1.0 / window_end_fraction) / record_s


@dataclasses.dataclass(frozen=True)
class ImpactFRF:
    """Averaged FRFs of an impact test over the accepted hits.

    Attributes
    ----------
    frequency_hz : (n_f,) frequencies of the zoomed band
    h1, h2 : (n_f, m) complex FRF estimates, strain per force (s^2), of the *windowed* records
    coherence : (n_f, m) ordinary coherence, 0..1
    force_spectra : (n_hits, n_f) windowed force spectrum of each accepted hit
    response_spectra : (n_hits, n_f, m) windowed response spectra
    hits : every hit found, accepted or not (with its reason)
    window_decay_per_s : 1/tau of the exponential window, the damping added to every pole
    record_s : length of each hit's record
    """

    frequency_hz: np.ndarray
    h1: np.ndarray
    h2: np.ndarray
    coherence: np.ndarray
    force_spectra: np.ndarray
    response_spectra: np.ndarray
    hits: tuple[Hit, ...]
    window_decay_per_s: float
    record_s: float

    @property
    def n_averages(self) -> int:
        """Number of hits averaged."""
        return int(self.force_spectra.shape[0])

    def averaged(self, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(H1, H2, coherence) from the accepted hits selected by boolean/int index ``keep``."""
        return _average(self.force_spectra[keep], self.response_spectra[keep])


def _average(force_spectra: np.ndarray, response_spectra: np.ndarray):
    gxx = np.mean(np.abs(force_spectra) ** 2, axis=0)[:, None]
    gyy = np.mean(np.abs(response_spectra) ** 2, axis=0)
    gxy = np.mean(np.conj(force_spectra)[:, :, None] * response_spectra, axis=0)
    h1 = gxy / gxx
    h2 = gyy / np.conj(gxy)
    coherence = np.abs(gxy) ** 2 / (gxx * gyy)
    return h1, h2, coherence


def impact_frf(t_s: np.ndarray, force: np.ndarray, response: np.ndarray, *, record_s: float,
               band_hz: tuple[float, float], window_end_fraction: float = 1e-4, pretrigger_s: float = 0.005,
               force_window_s: float = 0.05, zoom: int = 8, threshold_fraction: float = 0.05,
               full_scale: float | None = None, ringing_check_s: float = 0.25,
               max_ringing_fraction: float = 0.05) -> ImpactFRF:
    """Averaged H1/H2 and coherence of an impact test; see the module docstring.

    Parameters
    ----------
    t_s, force, response : samples (s; ue/s^2; ue, shape (n,) or (n, m))
    record_s : length of each hit's record, s (frequency lines 1 / record_s apart before zoom)
    band_hz : (low, high) band returned, Hz
    window_end_fraction : exponential window value at the end of the record (1e-4: the tails are so
        lightly damped that a 1 % truncation ripple, magnified by the damping correction, costs 7 % in mu)
    pretrigger_s : the record starts this long before the detected onset (keeps the whole filtered pulse)
    force_window_s : rectangular force window after the onset, s
    zoom : zero-padding factor (>= 1)
    threshold_fraction : hit detection threshold, fraction of the largest force
    full_scale : the response's clipping level (ue); a hit whose record reaches
        ``CLIP_FRACTION`` of it is rejected as clipped. None: no check.
    ringing_check_s : length of the stretch before a record checked for ringing, s
    max_ringing_fraction : largest accepted rms ratio of that stretch to the record's first second

    Raises
    ------
    ConfigError
        bad arguments, no hit found, or no hit left after rejection (the message lists why).
    """
    t_s, force, response, fs = _finite_signals(t_s, force, response, "impact record")
    if not record_s > 0.0:
        raise ConfigError(f"record_s = {record_s!r} must be > 0 s")
    low, high = band_hz
    if not 0.0 <= low < high <= 0.5 * fs:
        raise ConfigError(f"band_hz = {band_hz!r} must satisfy 0 <= low < high <= Nyquist ({0.5 * fs:g} Hz)")
    if high * record_s < 10.0:
        raise ConfigError(f"record_s = {record_s:g} s is too short for a band up to {high:g} Hz; "
                          f"accepted: record_s >= {10.0 / high:.3g} s (10 periods)")
    if isinstance(zoom, bool) or not isinstance(zoom, int) or zoom < 1:
        raise ConfigError(f"zoom = {zoom!r} must be an integer >= 1")
    if t_s[-1] - t_s[0] < record_s:
        raise ConfigError(f"impact record is too short: {t_s[-1] - t_s[0]:.4g} s of data, record_s = {record_s:g} s "
                          "is needed after a hit")
    decay = exponential_window_decay_per_s(record_s, window_end_fraction)
    record_n = int(round(record_s * fs))
    pre_n = int(round(pretrigger_s * fs))
    hits = list(detect_hits(t_s, force, record_s=record_s, threshold_fraction=threshold_fraction))
    check_n = int(round(ringing_check_s * fs))
    first_n = min(record_n, int(round(fs)))
    window = np.exp(-decay * np.arange(record_n) / fs)
    force_mask = np.arange(record_n) < pre_n + int(round(force_window_s * fs))
    n_fft = zoom * record_n
    freqs = np.fft.rfftfreq(n_fft, 1.0 / fs)
    band = (freqs >= low) & (freqs <= high)
    xs, ys = [], []
    for i, hit in enumerate(hits):
        start = hit.onset_index - pre_n
        if hit.accepted and start < 0:
            hit = hits[i] = dataclasses.replace(hit, reason="record too short: the hit comes before the "
                                                f"{pretrigger_s:g} s pretrigger")
        if hit.accepted:
            segment = response[start:start + record_n]
            if full_scale is not None and np.max(np.abs(segment)) >= CLIP_FRACTION * full_scale:
                hit = hits[i] = dataclasses.replace(hit, reason=(
                    f"clipped: the response reaches {np.max(np.abs(segment)):.4g} ue, full scale {full_scale:g} ue"))
        if hit.accepted and start > 0:
            before = response[max(0, start - check_n):start]
            # Over all channels together, so that a weakly responding transfer channel's noise does not count.
            ratio = float(np.sqrt(np.mean(before**2) / np.mean(segment[:first_n] ** 2)))
            if ratio > max_ringing_fraction:
                hit = hits[i] = dataclasses.replace(hit, reason=(
                    f"still ringing: the response before the hit has {100.0 * ratio:.1f} % of the hit's rms "
                    f"(> {100.0 * max_ringing_fraction:g} %); stop the tail between hits"))
        if not hit.accepted:
            continue
        xs.append(np.fft.rfft(force[start:start + record_n] * force_mask * window, n_fft)[band])
        ys.append(np.fft.rfft(segment * window[:, None], n_fft, axis=0)[band])
    if not xs:
        reasons = "; ".join(f"hit at {h.onset_s:.4g} s: {h.reason}" for h in hits)
        raise ConfigError(f"no usable hammer hit: {len(hits)} found, all rejected ({reasons})")
    force_spectra, response_spectra = np.array(xs), np.array(ys)
    h1, h2, coherence = _average(force_spectra, response_spectra)
    return ImpactFRF(freqs[band], h1, h2, coherence, force_spectra, response_spectra, tuple(hits), decay, record_s)
