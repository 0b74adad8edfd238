"""What a long command prints while it runs: a progress line per run, and the nodes' log in a file.

The main job runs every node of a run in its own process (``--processes``, each process's log in
its run's log folder) or all in this one; there rclpy's log lines (every node's INFO, and a WARN
whenever something is wrong) would interleave with the results. So for each run:

* :func:`watched_run` names the run's log folder first, sends this process's file descriptor 2 --
  where rcutils writes every node's log line -- to ``nodes.log`` there for the duration of the run
  (:func:`node_log_to_file`), and afterwards repeats the WARN and ERROR lines the run's logs gained
  (nothing, on a run that went well);
* :class:`ProgressReport` shows the run's rig time against its length, with the elapsed wall time and
  an ETA from the rate so far: redrawn in place on a terminal, one line per tenth of the run
  otherwise (a file, CI), each line flushed. A run that ends once it has settled reads "of at most".

ROS-free: the progress report takes the rig time it is given; the log redirection is plain file
descriptors.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import sys
import time
from typing import Callable, Iterator, TextIO

__all__ = ["ProgressReport", "node_log_to_file", "watched_run", "OWN_LOG"]

#: The log file, in a run's log folder, of the nodes that run in this process.
OWN_LOG = "nodes.log"

#: Log levels a successful run does not produce (rcutils' console format starts a line with ``[LEVEL]``).
PROBLEM_LEVELS = ("[WARN]", "[ERROR]", "[FATAL]")


class ProgressReport:
    """``report(rig_time_s)``: the progress of one run of ``total_s`` of rig time, on ``stream``.

    On a terminal the line is redrawn in place (a carriage return) at every call; otherwise a line is written each
    time another tenth of the run is done. :meth:`finish` ends the line. ``clock`` is the wall clock
    (monotonic seconds), for the elapsed time and the ETA.
    """

    WIDTH = 24  # characters of the bar

    def __init__(self, label: str, total_s: float, stream: TextIO | None = None, *, tty: bool | None = None,
                 clock: Callable[[], float] = time.monotonic, at_most: bool = False):
        self.label = label
        self.at_most = at_most
        self.total_s = float(total_s)
        self.stream = sys.stdout if stream is None else stream
        self.tty = self.stream.isatty() if tty is None else tty
        self._clock = clock
        self._start = clock()
        self._tenths = -1
        self._drawn = False

    def __call__(self, rig_time_s: float) -> None:
        """Report that the run has reached ``rig_time_s``."""
        fraction = min(max(rig_time_s / self.total_s, 0.0), 1.0) if self.total_s > 0 else 1.0
        if not self.tty:
            tenths = int(fraction * 10 + 1e-9)
            if tenths <= self._tenths:
                return
            self._tenths = tenths
        line = self.line(rig_time_s, fraction)
        if self.tty:
            self.stream.write("\r" + line)
            self._drawn = True
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def line(self, rig_time_s: float, fraction: float) -> str:
        """The progress line: label, bar, rig time of total, elapsed wall time and ETA."""
        elapsed = self._clock() - self._start
        filled = int(round(fraction * self.WIDTH))
        bar = "#" * filled + "." * (self.WIDTH - filled)
        eta = f"ETA {_duration(elapsed * (1 - fraction) / fraction)}" if 0 < fraction < 1 else ""
        return (f"  {self.label} [{bar}] {rig_time_s:6.1f} of {'at most ' if self.at_most else ''}"
                f"{self.total_s:g} s rig time, "
                f"{_duration(elapsed)} wall {eta}").rstrip()

    def finish(self) -> None:
        """End the progress line (on a terminal: move to the next line)."""
        if self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}" if seconds >= 60 else f"{seconds} s"


def _problems(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith(PROBLEM_LEVELS)]


@contextlib.contextmanager
def node_log_to_file(path: pathlib.Path) -> Iterator[None]:
    """Within the block, file descriptor 2 (where rcutils writes every in-process node's log) appends to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(path, "ab") as log:
            os.dup2(log.fileno(), 2)
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)


@contextlib.contextmanager
def watched_run(label: str, log_dir: pathlib.Path, total_s: float, stream: TextIO | None = None,
                problems_stream: TextIO | None = None, at_most: bool = False) -> Iterator[ProgressReport]:
    """One run as a command shows it: where its logs go, its progress, and afterwards its problems.

    Prints ``<label>: node logs in <log_dir>/`` first; within the block this process's node log goes to
    ``<log_dir>/nodes.log`` (the other processes of a process graph write their own files there) and the
    yielded :class:`ProgressReport` draws the progress; after it (also when the block raises) every
    WARN/ERROR/FATAL line the run's logs gained is repeated on ``problems_stream`` (stderr), at most 10.
    """
    out = sys.stdout if stream is None else stream
    log_dir = pathlib.Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    print(f"{label}: node logs in {log_dir}/", file=out, flush=True)
    before = {p.name: p.stat().st_size for p in log_dir.glob("*.log")}
    progress = ProgressReport(label, total_s, out, at_most=at_most)
    try:
        with node_log_to_file(log_dir / OWN_LOG):
            yield progress
    finally:
        progress.finish()
        problems = []
        for path in sorted(log_dir.glob("*.log")):
            with open(path, "rb") as log:
                log.seek(before.get(path.name, 0))
                problems += [f"{path.name}: {line}" for line in _problems(log.read().decode("utf-8", "replace"))]
        err = sys.stderr if problems_stream is None else problems_stream
        for line in problems[:10]:
            print(f"  {line}", file=err, flush=True)
        if len(problems) > 10:
            print(f"  ... and {len(problems) - 10} more in {log_dir}/", file=err, flush=True)
