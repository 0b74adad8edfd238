"""The continuation driver's steady-state test: a window is steady only when every tail is, controlled or not."""

import math

import pytest

from tail_controllers.cbc_driver import CBCDriverSettings, ContinuationDriver

PERIOD_NS = 500_000  # 2 kHz
#: The right tail controlled alone, at 8.8 Hz (the settings of README's "the right tail controlled alone").
SETTINGS = CBCDriverSettings(excitation="primary", frequency_hz=8.8, tails=("right",), start_ue=50.0, stop_ue=50.0,
                             step_ue=5.0, initial_forcing_g=1.3)


def _next_stage(left_transient_ue: float) -> str:
    """Feed the first trial's settle and window; return the stage of the segment the driver asks for next.

    The right tail sits steadily on 50 ue at 8.8 Hz; the uncontrolled left tail has its steady 17 ue plus a
    free transient of ``left_transient_ue`` in the closed loop's slow mode (9.17 Hz, decaying at 0.07 1/s).
    """
    driver = ContinuationDriver(SETTINGS, PERIOD_NS)
    first = driver.segments()
    assert [s.step.stage for s in first] == ["settle", "measure"]
    w, wt = 2 * math.pi * 8.8, 2 * math.pi * 9.17
    k = 0
    while True:
        t = k * PERIOD_NS * 1e-9
        right = 50.0 * math.cos(w * t - 0.3)
        left = 17.0 * math.cos(w * t + 0.2) + left_transient_ue * math.exp(-0.07 * t) * math.cos(wt * t)
        driver.take(k * PERIOD_NS, (right, left), (0.0, 0.0))
        new = driver.segments()
        if new:
            return new[0].step.stage
        k += 1
        assert t < 2.0, "the driver did not close its first window"


def test_a_steady_rig_closes_the_window_and_starts_the_next_trial():
    assert _next_stage(0.0) == "settle"


@pytest.mark.parametrize("transient_ue", [0.5, 2.0])
def test_a_transient_in_the_uncontrolled_tail_keeps_the_driver_measuring(transient_ue):
    # The right tail alone is perfectly steady; the left's slow transient (which the coupling feeds into the
    # right tail's control force) must hold the window open: another measurement window, not a new trial.
    assert _next_stage(transient_ue) == "measure"
