"""Where an absorber's frequency comes from: fixed, the excitation generator, or the strain itself.

The PPF absorber is tuned to the tail's response frequency, the saturation
absorber to half of it (chs. 6, 7: "a fast frequency-detection algorithm").
The *response* frequency is the excitation frequency for the exciter
(primary resonance, the tail responds at W) and half of it for the shaker
(principal parametric resonance, the tail responds at W/2):

* :func:`response_frequency_hz` -- from the excitation segment covering the
  sample (the generator tells the controller its frequency on
  ``/excitation/segments``); None when it is not a sine.
* :class:`ZeroCrossingTracker` -- estimated online from the strain: the strain
  is band-limited (DC-blocking high-pass at ``band_low_hz``, low-pass at
  ``band_high_hz``), upward zero crossings are found with hysteresis (the
  signal must first go below ``-hysteresis_ue``, so noise near zero cannot
  make extra crossings) and located by linear interpolation between samples,
  and the frequency is the number of periods over the time spanned by the
  last ``periods`` of them. It locks after ``periods`` periods and unlocks
  when no crossing has come for three periods (the response died away).
* :func:`tuned_frequency_hz` -- an absorber's w_f from its settings: fixed,
  or ``ratio`` times the tracked response frequency, falling back to the
  fixed frequency while no tracked value exists; plus ``detuning_rad_s``.
"""

from __future__ import annotations

import collections
import math

from tail_common.segments import Segment

from .filters import FirstOrderFilter
from .settings import AbsorberSettings, TrackerSettings

__all__ = ["response_frequency_hz", "ZeroCrossingTracker", "tuned_frequency_rad_s"]


def response_frequency_hz(segment: Segment | None) -> float | None:
    """The tails' response frequency under ``segment``: W (exciter) or W/2 (shaker); None if not a sine."""
    if segment is None or segment.waveform != "sine" or segment.amplitude_g == 0.0:
        return None
    return segment.frequency_hz if segment.output == "exciter" else 0.5 * segment.frequency_hz


class ZeroCrossingTracker:
    """Response frequency from upward zero crossings of the band-limited strain (module docstring)."""

    def __init__(self, settings: TrackerSettings, sample_rate_hz: float):
        self.settings = settings
        self._high = FirstOrderFilter("high", settings.band_low_hz, sample_rate_hz)
        self._low = FirstOrderFilter("low", settings.band_high_hz, sample_rate_hz)
        self._period_s = 1.0 / sample_rate_hz
        self._crossings: collections.deque[float] = collections.deque(maxlen=settings.periods + 1)
        self._armed = False
        self._previous = 0.0
        self.frequency_hz: float | None = None

    def reset(self, strain_ue: float) -> None:
        """Forget every crossing; the filters settle on ``strain_ue``."""
        self._high.reset(strain_ue)
        self._low.reset(0.0)
        self._crossings.clear()
        self._armed = False
        self._previous = 0.0
        self.frequency_hz = None

    def update(self, t_s: float, strain_ue: float) -> float | None:
        """Take the sample at ``t_s``; returns the locked frequency (Hz) or None."""
        x = self._low(self._high(strain_ue))
        if x < -self.settings.hysteresis_ue:
            self._armed = True
        elif self._armed and x >= 0.0 > self._previous:
            self._armed = False
            self._crossings.append(t_s - self._period_s * x / (x - self._previous))
            if len(self._crossings) == self._crossings.maxlen:
                f = self.settings.periods / (self._crossings[-1] - self._crossings[0])
                s = self.settings
                self.frequency_hz = f if s.band_low_hz <= f <= s.band_high_hz else None
        self._previous = x
        if self.frequency_hz is not None and t_s - self._crossings[-1] > 3.0 / self.frequency_hz:
            self._crossings.clear()
            self.frequency_hz = None
        return self.frequency_hz


def tuned_frequency_rad_s(settings: AbsorberSettings, ratio: float, excitation_response_hz: float | None,
                          estimated_response_hz: float | None) -> float:
    """Absorber frequency w_f (rad/s): see the module docstring; never below 1 % of the fixed frequency."""
    tuning = settings.tuning
    tracked = (excitation_response_hz if tuning == "excitation" else estimated_response_hz if tuning == "estimated"
               else None)
    f = settings.frequency_hz if tracked is None else ratio * tracked
    return max(2.0 * math.pi * f + settings.detuning_rad_s, 0.02 * math.pi * settings.frequency_hz)
