"""The rig bridge's real-time account of a run: what the main job keeps (summary.json) and prints.

The account is the bridge's last ``/diagnostics`` values (:class:`tail_rig_bridge.bridge_core.BridgeCore`
counters and :class:`tail_common.realtime.LoopAccount`), as :class:`~tail_bringup.recorded_run.RecordedRun`
holds them, and what the recorder missed (``recorder_missing``, by :func:`~tail_bringup.recorded_run.record_run`).
"""

from __future__ import annotations

__all__ = ["REALTIME_KEYS", "MAX_LATE_FRACTION", "realtime_account", "format_realtime", "late_fraction",
           "closed_loop_verdict"]

#: Largest fraction of samples with a late command for which a closed-loop run through the bridge stands as
#: the control law's result. Measured (README, "Rig bridge", acceptance check 1): at 1 kHz, 1 % late, the
#: cubic feedback's steady amplitudes equal the lockstep ones within 0.01 %; at 2 kHz on a 2-core machine,
#: 94 % late, the feedback is lost (a late command is never applied: the target holds the previous one).
#: Between the two the effect is not measured; 5 % is the bound we stand behind.
MAX_LATE_FRACTION = 0.05

#: The bridge's real-time figures the report keeps (its ``/diagnostics`` keys: LoopAccount
#: and the bridge's counters).
REALTIME_KEYS = ("recorder_missing", "samples", "lost_samples", "duplicate_samples", "reordered_samples",
                 "target_late_samples", "arms",
                 "rt_samples", "rt_missed_samples", "rt_missed_fraction", "rt_late_right", "rt_late_left",
                 "rt_late_answers", "rt_latency_mean_us", "rt_latency_p50_us", "rt_latency_p99_us",
                 "rt_latency_max_us", "rt_latency_histogram_us")


def realtime_account(bridge: dict) -> dict:
    """The run's real-time account from the bridge's last ``/diagnostics`` values (numbers where they are)."""
    out = {}
    for key in REALTIME_KEYS:
        value = bridge.get(key)
        try:
            out[key] = float(value) if "." in str(value) else int(value)
        except (TypeError, ValueError):
            out[key] = value
    return out


def _ms(value) -> str:
    return f"{value / 1000.0:.2f} ms" if isinstance(value, (int, float)) else "-"


def _n(value) -> str:
    return str(value) if isinstance(value, (int, float)) else "-"


def format_realtime(account: dict, controllers: bool = True) -> list[str]:
    """The account as the console prints it: samples and losses, late commands, latency, the recorder's misses.

    ``controllers`` False (an open-loop run with no controller in the loop): no command is awaited, so the
    late-command and latency figures are left out.
    """
    a = account
    lines = [f"real time (rig bridge): {_n(a.get('samples'))} samples published, {_n(a.get('lost_samples'))} lost "
             f"between target and bridge ({_n(a.get('duplicate_samples'))} duplicates, "
             f"{_n(a.get('reordered_samples'))} reordered dropped)"]
    if controllers:
        lines.append(f"late commands: right {_n(a.get('rt_late_right'))}, left {_n(a.get('rt_late_left'))} of "
                     f"{_n(a.get('rt_samples'))} samples (the target held {_n(a.get('target_late_samples'))}); "
                     f"latency sample off the wire -> command on the wire: p50 {_ms(a.get('rt_latency_p50_us'))}, "
                     f"p99 {_ms(a.get('rt_latency_p99_us'))}, max {_ms(a.get('rt_latency_max_us'))}")
    missing = a.get("recorder_missing")
    lines.append(f"recorder missed: {missing}" if missing else "recorder missed: nothing")
    return lines


def late_fraction(account: dict) -> float | None:
    """Fraction of the accounted samples with a late command (None when nothing was accounted).

    The account's own figure (``rt_missed_fraction``, :attr:`tail_common.realtime.LoopAccount.missed_fraction`),
    which is 0 before the first sample: an empty account is None here, not "nothing late".
    """
    fraction, samples = account.get("rt_missed_fraction"), account.get("rt_samples")
    if not isinstance(fraction, (int, float)) or not isinstance(samples, (int, float)) or samples <= 0:
        return None
    return fraction


def closed_loop_verdict(account: dict, sample_rate_hz: float) -> str | None:
    """None when a closed-loop run through the bridge kept up; else one line saying why it is not a result."""
    if account.get("arms") == 0:
        return ("not a closed-loop result: the rig was never armed (outputs at 0 V throughout); see the arming "
                "step's log, rig_arming.log")
    fraction = late_fraction(account)
    if fraction is None:
        return "no real-time account from the rig bridge: whether the commands were in time is unknown"
    if fraction <= MAX_LATE_FRACTION:
        return None
    return (f"not a closed-loop result: {100 * fraction:.1f} % of the samples had a late command (more than "
            f"{100 * MAX_LATE_FRACTION:g} %), so the controllers did not keep up with the rig's {sample_rate_hz:g} Hz "
            "and the target held stale voltages; run at a lower rate (--sample-rate-hz) or on a faster machine")
