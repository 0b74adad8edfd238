"""Linear modal parameters: half-power points, logarithmic decrement, rational-fraction fit, modal stiffness.

What each estimator returns, and how it maps to the plant's ODE
(``tail_model.model``; mass-normalised, strain u in ue, force in ue/s^2):

* A tail with the other **clamped** is one oscillator
  ``u'' + 2 mu u' + W^2 u + (nonlinear terms) = force`` with
  ``W^2 = w_i^2 + k``. Its pole is ``-mu +/- i sqrt(W^2 - mu^2)``: every
  estimator here returns the *undamped* natural frequency ``W / 2 pi``
  (``PlantParameters.clamped_frequency_hz``), the decay rate ``mu`` (1/s)
  and the damping ratio ``mu / W``. The ODE's ``w_i`` is
  ``sqrt(W^2 - k)``: it needs k.
* With **both tails free** the two modes are the eigenvalues of
  ``K = [[w1^2 + k, -k], [-k, w2^2 + k]]`` (about 9.09 and 9.34 Hz with the
  identified parameters); the dissertation's hammer frequencies 9.135 and
  9.05 Hz were measured this way, so they are *modal* frequencies, not w_i.
  :func:`modal_stiffness` turns a driving-point and a transfer FRF column into
  K itself (the model is mass normalised, so the modal constants scale the
  mode shapes absolutely), which gives w1, w2 and k from a linear test.
* The tails also have quadratic (airflow) damping ``mq u'|u'|``, whose
  equivalent viscous decay rate at amplitude a is ``4 mq W a / (3 pi)``
  (first-order averaging). Half-power points, log decrements and modal fits
  of a hammer test therefore measure the *equivalent* decay rate at the test
  amplitude, ``mu + 4 mq W a / (3 pi)`` -- with the identified parameters it
  exceeds mu already at 2 ue. :func:`free_decay` separates the two: it fits
  the envelope of a free decay with both terms, and returns mu and mq
  themselves (and, from the drift of the frequency with amplitude, the cubic
  coefficient).

Methods where the dissertation is silent or that go beyond it:

* Half-power points use the exact relation of a receptance
  ``1 / (W^2 - w^2 + 2 i s w)``: with the peak at ``w_p`` and the half-power
  points ``w_1 < w_2``, ``s w_d = (w_2^2 - w_1^2) / 4`` and
  ``w_d^2 = w_p^2 + s^2`` (derived by setting ``|H|^2`` to half its maximum,
  a quadratic in w^2), solved for s; the classic ``(w_2 - w_1) / 2 w_n`` agrees
  to O(zeta^2). The peak is located by fitting ``1 / |H|^2``, which is exactly
  quadratic in w^2 for one mode, to the samples above half power.
* The multi-point estimator is a global rational-fraction fit with a common
  denominator over every response channel (Richardson & Formenti), written in
  the normalised band variable ``z = (s - i w_c) / half_width`` (complex
  coefficients: only the in-band poles are modelled; the out-of-band
  conjugates and residual modes are absorbed by ``numerator_extra`` extra
  numerator orders) and solved by Sanathanan-Koerner iterations, which turn
  Levy's linearised equation error into the output error |N/D - H|.
  sdypy-EMA (LSCF + LSFD) was tried first and not used: on exact analytic
  FRFs of the two-tail model it returned the lower mode's damping 4 % off at
  the right order and garbage at higher orders, and its automatic pole
  selection (``select_closest_poles``) returned no pole; its z-domain model
  spans 0 Hz to the band's top, while our band is a zoom of 2-3 Hz around
  9 Hz with damping ratios of 2e-4 (0.8 % with the window).
* Uncertainty of the hammer estimates: jackknife over hits
  (:mod:`tail_identification.estimates`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import integrate, optimize

from tail_common.errors import ConfigError
from tail_common.signal_fits import harmonic_fit

from .estimates import CONFIDENCE, Estimate, jackknife_estimates, least_squares_estimates
from .frf import ImpactFRF, check_not_clipped, impact_frf, sample_rate_hz

__all__ = [
    "HalfPower",
    "half_power",
    "ModalFit",
    "rational_fraction_fit",
    "ImpactModes",
    "identify_impact_modes",
    "ModalStiffness",
    "modal_stiffness",
    "FreeDecay",
    "free_decay",
]


# -- half-power points ---------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class HalfPower:
    """Result of :func:`half_power` (window correction applied).

    ``natural_frequency_hz`` is undamped (W / 2 pi), ``decay_rate_per_s`` the
    pole's real part with the sign changed (mu for a linear tail),
    ``damping_ratio`` their ratio; ``peak_hz`` and ``half_power_hz`` are the
    points read off the (windowed) FRF.
    """

    natural_frequency_hz: float
    damping_ratio: float
    decay_rate_per_s: float
    peak_hz: float
    half_power_hz: tuple[float, float]


def half_power(frequency_hz: np.ndarray, frf: np.ndarray, *, window_decay_per_s: float = 0.0) -> HalfPower:
    """Natural frequency and damping of the one mode in ``frf`` from its half-power points.

    Parameters
    ----------
    frequency_hz : (n,) frequencies, ascending, finely spaced (zoomed)
    frf : (n,) complex receptance around one isolated mode
    window_decay_per_s : exponential-window decay to subtract (ImpactFRF.window_decay_per_s)
    """
    f = np.asarray(frequency_hz, dtype=float)
    power = np.abs(np.asarray(frf)) ** 2
    if f.ndim != 1 or power.shape != f.shape or len(f) < 8:
        raise ConfigError("half_power needs matching 1-D frequency_hz and frf with at least 8 points")
    i = int(np.argmax(power))
    above = power >= 0.5 * power[i]
    lo, hi = i, i
    while lo > 0 and above[lo - 1]:
        lo -= 1
    while hi < len(f) - 1 and above[hi + 1]:
        hi += 1
    if lo == 0 or hi == len(f) - 1:
        raise ConfigError(f"the FRF peak at {f[i]:.4g} Hz has no half-power point inside the band "
                          f"{f[0]:.4g}..{f[-1]:.4g} Hz; widen band_hz or shorten the record")
    if hi - lo < 4:
        raise ConfigError(f"the FRF peak at {f[i]:.4g} Hz spans {hi - lo + 1} frequency lines above half power; "
                          "raise zoom for a finer grid")
    w2 = (2.0 * math.pi * f) ** 2
    # 1/|H|^2 is exactly quadratic in w^2 for one receptance mode, a (x - x_p)^2 + m: fitted to the samples
    # above half power, its minimum m is the peak and its level 2 m is crossed at x_p -/+ sqrt(m / a).
    a, b, c = np.polyfit(w2[lo:hi + 1], 1.0 / power[lo:hi + 1], 2)
    x_peak = -b / (2.0 * a)
    inverse_peak = c - b * b / (4.0 * a)
    if not (a > 0.0 and inverse_peak > 0.0 and w2[lo] < x_peak < w2[hi]):
        raise ConfigError(f"the FRF around {f[i]:.4g} Hz is not a single resonance peak (1/|H|^2 is not a convex "
                          "parabola in w^2 there)")
    x1, x2 = x_peak - math.sqrt(inverse_peak / a), x_peak + math.sqrt(inverse_peak / a)
    d = 0.25 * (x2 - x1)  # = s * w_d
    s = math.sqrt(0.5 * (-x_peak + math.sqrt(x_peak * x_peak + 4.0 * d * d)))
    wd2 = x_peak + s * s
    mu = s - window_decay_per_s
    wn = math.sqrt(wd2 + mu * mu)
    return HalfPower(wn / (2.0 * math.pi), mu / wn, mu, math.sqrt(x_peak) / (2.0 * math.pi),
                     (math.sqrt(x1) / (2.0 * math.pi), math.sqrt(x2) / (2.0 * math.pi)))


# -- rational-fraction fit -------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ModalFit:
    """Modes of a global rational-fraction fit, sorted by frequency; window correction applied.

    Attributes
    ----------
    poles_rad_s : (M,) poles -decay + i w_d (rad/s), Im > 0
    natural_frequency_hz : (M,) undamped |p| / 2 pi
    damping_ratio : (M,) decay / |p|
    residues : (M, m) residue of each mode in each channel (s), H ~ r / (s - p) near p
    modal_constants : (M, m) 2 i Im(p) r: phi_j phi_ref for mass-normalised real modes (should be real)
    fitted : (n_f, m) the rational fraction on the fitted (windowed) grid
    relative_residual : rms |fit - data| / rms |data|
    """

    poles_rad_s: np.ndarray
    natural_frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    residues: np.ndarray
    modal_constants: np.ndarray
    fitted: np.ndarray
    relative_residual: float


def rational_fraction_fit(frequency_hz: np.ndarray, frf: np.ndarray, n_modes: int, *, numerator_extra: int = 4,
                          window_decay_per_s: float = 0.0, iterations: int = 30) -> ModalFit:
    """Common-denominator rational-fraction fit of one or more FRF channels; see the module docstring.

    Parameters
    ----------
    frequency_hz : (n,) band of the FRF
    frf : (n,) or (n, m) complex FRFs (one reference, m responses)
    n_modes : number of modes in the band
    numerator_extra : numerator orders beyond n_modes - 1 (residual terms)
    window_decay_per_s : exponential-window decay added to every pole, subtracted here
    """
    f = np.asarray(frequency_hz, dtype=float)
    h = np.asarray(frf, dtype=complex)
    if h.ndim == 1:
        h = h[:, None]
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 1:
        raise ConfigError(f"n_modes = {n_modes!r} must be an integer >= 1")
    n_num = n_modes + numerator_extra
    if f.ndim != 1 or h.shape[0] != len(f) or len(f) < 2 * (n_modes + n_num):
        raise ConfigError(f"rational_fraction_fit needs a 1-D band of at least {2 * (n_modes + n_num)} frequencies "
                          f"matching frf rows, got {f.shape} and {h.shape}")
    w = 2.0 * math.pi * f
    center, half_width = 0.5 * (w[0] + w[-1]), 0.5 * (w[-1] - w[0])
    z = 1j * (w - center) / half_width
    zd = z[:, None] ** np.arange(n_modes)
    zn = z[:, None] ** np.arange(n_num)
    m = h.shape[1]
    weight = np.ones(len(f))
    d = np.zeros(n_modes, dtype=complex)
    for _ in range(iterations):
        rows = np.zeros((m * len(f), n_modes + m * n_num), dtype=complex)
        rhs = np.empty(m * len(f), dtype=complex)
        for j in range(m):
            block = slice(j * len(f), (j + 1) * len(f))
            rows[block, :n_modes] = -(weight * h[:, j])[:, None] * zd
            rows[block, n_modes + j * n_num:n_modes + (j + 1) * n_num] = weight[:, None] * zn
            rhs[block] = weight * h[:, j] * z**n_modes
        solution, *_ = np.linalg.lstsq(rows, rhs, rcond=None)
        previous, d = d, solution[:n_modes]
        numerators = solution[n_modes:].reshape(m, n_num)
        denominator = z**n_modes + zd @ d
        weight = 1.0 / np.abs(denominator)
        if np.max(np.abs(d - previous)) <= 1e-13 * (1.0 + np.max(np.abs(d))):
            break
    coefficients = np.r_[1.0, d[::-1]]  # highest power first for np.roots
    roots = np.roots(coefficients)
    poles_windowed = 1j * center + half_width * roots
    derivative = np.polyder(coefficients)
    order = np.argsort(poles_windowed.imag)
    roots, poles_windowed = roots[order], poles_windowed[order]
    in_band = (poles_windowed.imag >= w[0]) & (poles_windowed.imag <= w[-1]) & (poles_windowed.real < 0.0)
    if not np.all(in_band):
        bad = poles_windowed[~in_band][0]
        raise ConfigError(f"rational-fraction fit: a pole at {bad.imag / (2 * math.pi):.4g} Hz "
                          f"(decay {-bad.real:.3g} 1/s) is not a stable mode inside the band "
                          f"{f[0]:.4g}..{f[-1]:.4g} Hz; the band holds fewer than n_modes = {n_modes} modes")
    residues = np.array([[np.polyval(numerators[j][::-1], r) / np.polyval(derivative, r) * half_width
                          for j in range(m)] for r in roots])
    poles = poles_windowed + window_decay_per_s
    fitted = np.column_stack([zn @ numerators[j] for j in range(m)]) / denominator[:, None]
    relative = float(np.sqrt(np.mean(np.abs(fitted - h) ** 2) / np.mean(np.abs(h) ** 2)))
    return ModalFit(poles, np.abs(poles) / (2.0 * math.pi), -poles.real / np.abs(poles), residues,
                    2j * poles.imag[:, None] * residues, fitted, relative)


# -- impact test: two passes and jackknife ---------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ImpactModes:
    """Modal identification of an impact test (:func:`identify_impact_modes`).

    ``natural_frequency_hz``, ``damping_ratio`` and ``decay_rate_per_s`` hold
    one :class:`Estimate` per mode (jackknife over hits); ``half_power`` the
    half-power estimates of the first channel when there is one mode (else
    None), with ``half_power_damping_ratio`` its jackknife estimate.
    """

    frf: ImpactFRF
    fit: ModalFit
    natural_frequency_hz: tuple[Estimate, ...]
    damping_ratio: tuple[Estimate, ...]
    decay_rate_per_s: tuple[Estimate, ...]
    half_power: HalfPower | None
    half_power_natural_frequency_hz: Estimate | None
    half_power_damping_ratio: Estimate | None


def identify_impact_modes(t_s: np.ndarray, force: np.ndarray, response: np.ndarray, *, n_modes: int,
                          band_hz: tuple[float, float], record_s: float, confidence: float = CONFIDENCE,
                          numerator_extra: int = 4, **frf_options) -> ImpactModes:
    """Natural frequencies and damping of an impact test, with jackknife uncertainties over the hits.

    The averaged H1 (:func:`tail_identification.frf.impact_frf`) is fitted
    by :func:`rational_fraction_fit`; each estimate is repeated with every
    accepted hit left out in turn (at least 2 hits). ``frf_options`` go to
    :func:`~tail_identification.frf.impact_frf` (``window_end_fraction``,
    ``zoom``, ``full_scale``, ...).
    """
    frf = impact_frf(t_s, force, response, record_s=record_s, band_hz=band_hz, **frf_options)
    if frf.n_averages < 2:
        raise ConfigError(f"an impact test needs at least 2 accepted hits to average and to estimate an uncertainty; "
                          f"got {frf.n_averages} of {len(frf.hits)}"
                          + "".join(f"; hit at {h.onset_s:.4g} s: {h.reason}" for h in frf.hits if h.reason))

    def estimate(h1: np.ndarray) -> tuple[ModalFit, HalfPower | None]:
        modes = rational_fraction_fit(frf.frequency_hz, h1, n_modes, numerator_extra=numerator_extra,
                                      window_decay_per_s=frf.window_decay_per_s)
        hp = half_power(frf.frequency_hz, h1[:, 0], window_decay_per_s=frf.window_decay_per_s) if n_modes == 1 else None
        return modes, hp

    def values(modes: ModalFit, hp: HalfPower | None) -> np.ndarray:
        out = [modes.natural_frequency_hz, modes.damping_ratio, -modes.poles_rad_s.real]
        if hp is not None:
            out.append([hp.natural_frequency_hz, hp.damping_ratio])
        return np.concatenate(out)

    fit, hp = estimate(frf.h1)
    full = values(fit, hp)
    n = frf.n_averages
    loo = np.array([values(*estimate(frf.averaged(np.arange(n) != i)[0])) for i in range(n)])
    est = jackknife_estimates(full, loo, confidence=confidence)
    k = n_modes
    return ImpactModes(frf, fit, tuple(est[:k]), tuple(est[k:2 * k]), tuple(est[2 * k:3 * k]), hp,
                       est[3 * k] if hp is not None else None, est[3 * k + 1] if hp is not None else None)


# -- physical stiffness from modes -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ModalStiffness:
    """Stiffness matrix of the mass-normalised model, rebuilt from identified modes.

    ``stiffness_per_s2`` = Phi diag(W_m^2) Phi^T, ``mode_shapes`` Phi
    (channels x modes, mass normalised), ``orthogonality_error`` =
    max |Phi^T Phi - I| (0 for a consistent, mass-normalised modal model).
    Damping is not rebuilt: the tails' damping is not proportional
    (mu1 != mu2 with modes 0.25 Hz apart), so real modes do not carry it;
    each tail's mu comes from a clamped test (:func:`free_decay`).
    """

    stiffness_per_s2: np.ndarray
    mode_shapes: np.ndarray
    orthogonality_error: float

    @property
    def coupling_per_s2(self) -> float:
        """k = -K_12 of the two-tail model."""
        return float(-self.stiffness_per_s2[0, 1])

    def natural_frequency_hz(self, channel: int) -> float:
        """The ODE's w_i / 2 pi of channel i: sqrt(K_ii - k) / 2 pi."""
        return math.sqrt(self.stiffness_per_s2[channel, channel] - self.coupling_per_s2) / (2.0 * math.pi)


def modal_stiffness(fit: ModalFit, reference: int = 0) -> ModalStiffness:
    """K of a mass-normalised model from a fit of one FRF column (driving point ``reference``).

    The plant's ODE has unit modal mass by construction (forces are in
    ue/s^2), so for lightly damped real modes the modal constant
    ``A_jm = 2 i w_dm r_jm = phi_jm phi_ref,m`` scales the mode shapes
    absolutely: ``phi_ref,m = sqrt(A_ref,m)``, ``phi_jm = A_jm / phi_ref,m``.
    Needs as many channels as modes (square Phi).
    """
    constants = np.real(fit.modal_constants)  # (M, m); imaginary parts are fit error for real modes
    n_modes, channels = constants.shape
    if channels != n_modes:
        raise ConfigError(f"modal_stiffness needs as many response channels as modes; got {channels} channels, "
                          f"{n_modes} modes")
    driving = constants[:, reference]
    if not np.all(driving > 0.0):
        raise ConfigError(f"channel {reference} is not a driving-point FRF: its modal constants {driving} "
                          "are not all positive")
    shapes = (constants / np.sqrt(driving)[:, None]).T  # channels x modes
    squared = np.abs(fit.poles_rad_s) ** 2
    return ModalStiffness(shapes @ np.diag(squared) @ shapes.T, shapes,
                          float(np.max(np.abs(shapes.T @ shapes - np.eye(n_modes)))))


# -- free decay: logarithmic decrement and amplitude-dependent damping ---------------------------------
@dataclasses.dataclass(frozen=True)
class FreeDecay:
    """Result of :func:`free_decay`.

    Attributes
    ----------
    window_times_s, window_amplitudes_ue : centre and fitted amplitude of each window
    log_decrements : (n-1,) classic logarithmic decrement per period, ln(a_k / a_k+1) / periods
    damping_ratios : (n-1,) delta / sqrt(4 pi^2 + delta^2) for each, at amplitude sqrt(a_k a_k+1)
    linear_damping_per_s : mu, the envelope's decay rate at zero amplitude
    quadratic_damping_per_ue : mq, from the amplitude-proportional part 4 mq W a / (3 pi)
    natural_frequency_hz : undamped W / 2 pi at zero amplitude
    cubic_stiffness_per_s2_ue2 : alpha, from the frequency's drift 3 alpha a^2 / (8 W)
    amplitude_residuals_ue, phase_residuals_rad : residuals of the two fits
    """

    window_times_s: np.ndarray
    window_amplitudes_ue: np.ndarray
    log_decrements: np.ndarray
    damping_ratios: np.ndarray
    linear_damping_per_s: Estimate
    quadratic_damping_per_ue: Estimate
    natural_frequency_hz: Estimate
    cubic_stiffness_per_s2_ue2: Estimate
    amplitude_residuals_ue: np.ndarray
    phase_residuals_rad: np.ndarray


def _envelope(params: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """a(tau) solving a' = -mu a - c a^2 from a(0) = a0: a0 e^{-mu tau} / (1 + c a0 (1 - e^{-mu tau}) / mu)."""
    a0, mu, c = params
    growth = tau if mu * tau[-1] < 1e-9 else -np.expm1(-mu * tau) / mu
    return a0 * np.exp(-mu * tau) / (1.0 + c * a0 * growth)


def free_decay(t_s: np.ndarray, signal: np.ndarray, frequency_hz: float, *, window_periods: int = 10,
               min_windows: int = 6, full_scale: float | None = None,
               confidence: float = CONFIDENCE) -> FreeDecay:
    """Damping and frequency of one mode from its free decay (one tail, the other clamped).

    The record is cut into consecutive windows of ``window_periods`` periods
    (the dissertation used ten); each window's amplitude and phase come from
    :func:`tail_common.signal_fits.harmonic_fit` at the decay's
    frequency (refined once from the phase drift). Then

    * the classic logarithmic decrement between consecutive windows;
    * the envelope of first-order averaging, ``a' = -mu a - c a^2`` with
      ``c = 4 mq W / (3 pi)`` (viscous plus quadratic damping), fitted to the
      window amplitudes by nonlinear least squares under mu >= 0, c >= 0;
    * the phase ``phi(t) = phi0 + (w_d0 - w_fit) t + kappa int a^2 dt``, linear
      least squares, with ``kappa = 3 alpha / (8 W)`` the Duffing backbone,
      giving the zero-amplitude frequency and alpha.

    Windows whose amplitude is below 20 noise standard deviations (estimated
    from the harmonic fits' residuals) are dropped: there the amplitude
    estimate is biased by noise. Constant gains of the acquisition chain
    (the 100 Hz low-pass at 9 Hz: 3e-5) are not corrected.

    Parameters
    ----------
    t_s, signal : the free decay (s, ue), starting after the excitation has ended
    frequency_hz : its approximate frequency
    window_periods : periods per window
    min_windows : windows above the noise needed (more than the 3 envelope parameters)
    full_scale : clipping level of the channel (ue), checked if given
    """
    t_s = np.asarray(t_s, dtype=float)
    signal = np.asarray(signal, dtype=float)
    fs = sample_rate_hz(t_s, "free decay")
    if signal.shape != t_s.shape or not np.all(np.isfinite(signal)):
        raise ConfigError("free decay: signal must match t_s and be finite")
    if not frequency_hz > 0.0 or frequency_hz >= 0.5 * fs:
        raise ConfigError(f"frequency_hz = {frequency_hz!r} must be > 0 and below Nyquist ({0.5 * fs:g} Hz)")
    check_not_clipped(signal, full_scale, "free decay")
    duration = t_s[-1] - t_s[0] + 1.0 / fs
    n_windows = int(duration * frequency_hz // window_periods)
    if n_windows < min_windows:
        raise ConfigError(f"free decay is too short: {duration:.4g} s holds {n_windows} windows of {window_periods} "
                          f"periods at {frequency_hz:g} Hz; at least {min_windows} are needed "
                          f"({min_windows * window_periods / frequency_hz:.4g} s)")

    def windows(f_hz: float):
        n_per = int(round(window_periods / f_hz * fs))
        fits = [harmonic_fit(t_s[j * n_per:(j + 1) * n_per], signal[j * n_per:(j + 1) * n_per], f_hz)
                for j in range(len(t_s) // n_per)]
        centres = t_s[0] + (np.arange(len(fits)) + 0.5) * n_per / fs
        return fits, centres, n_per

    fits, centres, n_per = windows(frequency_hz)
    drift = np.polyfit(centres, np.unwrap([fit.phase_rad for fit in fits]), 1)[0]
    f_fit = frequency_hz + drift / (2.0 * math.pi)
    fits, centres, n_per = windows(f_fit)
    amplitude = np.array([fit.amplitude for fit in fits])
    noise_std = np.array([fit.residual_rms for fit in fits]) * math.sqrt(2.0 / n_per)
    keep = amplitude > 20.0 * noise_std
    if keep.sum() < min_windows:
        raise ConfigError(f"free decay has only {int(keep.sum())} windows with a response above the noise "
                          f"(largest amplitude {amplitude.max():.3g} ue, noise {np.median(noise_std):.2g} ue); "
                          f"{min_windows} are needed: excite more or record a decay that starts right after the hit")
    last = np.flatnonzero(keep)[-1] if keep.all() else np.flatnonzero(~keep)[0] - 1
    if last + 1 < min_windows:
        raise ConfigError(f"free decay reaches the noise after {last + 1} windows; {min_windows} are needed")
    sel = slice(0, last + 1)
    amplitude, centres = amplitude[sel], centres[sel]
    phases = np.unwrap([fit.phase_rad for fit in fits[sel]])
    delta = np.log(amplitude[:-1] / amplitude[1:]) / window_periods
    zeta = delta / np.sqrt(4.0 * math.pi**2 + delta**2)

    tau = centres - centres[0]
    w_fit = 2.0 * math.pi * f_fit
    rate = max(float(np.mean(delta)) * f_fit, 1e-6)  # mean decay rate, 1/s: the start for mu + c a
    start = np.array([amplitude[0], 0.5 * rate, 0.5 * rate / amplitude.mean()])
    scale = np.abs(start)
    result = optimize.least_squares(lambda x: _envelope(x * scale, tau) - amplitude, start / scale,
                                    bounds=([0.0, 0.0, 0.0], [np.inf, np.inf, np.inf]), method="trf",
                                    xtol=1e-15, ftol=1e-15, gtol=1e-15)
    (_, mu, c), _ = least_squares_estimates(result.x * scale, result.jac / scale, result.fun,
                                            confidence=confidence)
    # Phase: the decay oscillates at W - mu_e(a)^2 / (2 W) + kappa a^2 (mu_e = mu + c a, the damped-frequency
    # deficit of the amplitude-dependent damping, and the Duffing backbone), so with the envelope known
    # phi + int mu_e^2 / (2 W) = phi0 + (W - w_fit) tau + kappa int a^2 is linear in (phi0, W - w_fit, kappa).
    fine = np.linspace(0.0, tau[-1], 20 * len(tau))
    envelope = _envelope(result.x * scale, fine)
    a2 = np.interp(tau, fine, integrate.cumulative_trapezoid(envelope**2, fine, initial=0.0))
    deficit = np.interp(tau, fine, integrate.cumulative_trapezoid((mu.value + c.value * envelope) ** 2 / (2.0 * w_fit),
                                                                  fine, initial=0.0))
    design = np.column_stack([np.ones_like(tau), tau, a2])
    coef, *_ = np.linalg.lstsq(design, phases + deficit, rcond=None)
    phase_residuals = phases + deficit - design @ coef
    (_, dw, kappa), _ = least_squares_estimates(coef, design, phase_residuals, confidence=confidence)
    wn = w_fit + dw.value
    natural = dw.scaled(1.0 / (2.0 * math.pi))
    natural = Estimate(natural.value + w_fit / (2.0 * math.pi), natural.std, natural.low + w_fit / (2.0 * math.pi),
                       natural.high + w_fit / (2.0 * math.pi), confidence)
    quadratic = c.scaled(3.0 * math.pi / (4.0 * wn))
    cubic = kappa.scaled(8.0 * wn / 3.0)
    return FreeDecay(centres, amplitude, delta, zeta, mu, quadratic, natural, cubic, result.fun, phase_residuals)
