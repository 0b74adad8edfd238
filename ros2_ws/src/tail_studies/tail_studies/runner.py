"""Running a parameter study on Dask: chunks as tasks, finished chunks on disk, a tidy Parquet table.

:func:`run_study` takes a validated :class:`~tail_studies.spec.StudySpec` and an output
folder. The design (:func:`~tail_studies.spec.expand_design`) is cut into chunks of
``chunk_points`` consecutive points; each chunk is one Dask task that runs
:func:`~tail_studies.measures.measure_chunk` (the batch engine over all its points, or the
identification pipeline point by point) and returns a table. The client writes every finished chunk
at once, atomically, to ``chunks/chunk_NNNNN.parquet``:

* **Resume**: a chunk whose file exists is never recomputed. Running the same study into the same
  folder again (after a Ctrl-C, a crash, a lost cluster, or ``time_budget_s``) computes only the rest.
  The folder remembers the study (``study.json``: its source and SHA-256); another study in the same
  folder is refused.
* **Failures**: a chunk whose task raises is reported on stderr with its points (ids and axis ranges)
  and submitted once more; if it fails again it is reported as failed, in ``failed_chunks.json``, the
  rest of the study still completes, and :class:`StudyResult` lists it (the command exits 1).
  A worker that dies mid-chunk is Dask's business: the scheduler re-runs the chunk elsewhere (or on
  the restarted worker), which is what the kill test checks.
* **Determinism**: every point's result depends only on the study file and that point (the design is
  expanded from the file; the batch engine is elementwise and the measures' fits add up each point's
  samples on their own), so the table is the same whatever the number of workers, the order chunks
  finish in, or the other points of a chunk.

The table ``results.parquet`` (pandas/pyarrow) joins the design (``point_id`` and the axis columns)
with the measures of every finished chunk, in point order (a study stopped early -- by its time
budget or by failed chunks -- still gets the table of what it has, marked ``complete: false``), and
carries in its Parquet metadata (key ``tail_testbed.study``) the study's source, its SHA-256, the
package versions and the seeds (the random design's and, for identification, the seed axis);
``manifest.json`` holds the same, readable without pyarrow.

Execution: with no ``scheduler`` an embedded ``distributed.LocalCluster`` (worker processes, one
thread each: the numpy work holds the GIL; ``workers`` default: the machine's cores), else
``distributed.Client(scheduler)`` -- any running Dask cluster, whose workers must have this package
and its dependencies installed (the same ``requirements.txt``); nothing else changes. Progress: one
line on stderr, chunks and points done, elapsed time and an ETA from the rate so far.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import pathlib
import sys
import tempfile
import time
from typing import Callable, Sequence

from tail_common.errors import ConfigError

from .measures import measure_chunk
from .spec import StudySpec, expand_design, spec_digest, study_from_mapping

__all__ = ["StudyResult", "run_study", "run_chunk", "read_results", "study_metadata", "default_workers"]

#: Key of the study's metadata in the Parquet schema.
METADATA_KEY = b"tail_testbed.study"


@dataclasses.dataclass(frozen=True)
class StudyResult:
    """What :func:`run_study` did: the table's path, the counts, and failed chunks (index -> message)."""

    results_path: pathlib.Path | None
    n_points: int
    n_chunks: int
    computed_chunks: int
    reused_chunks: int
    failed_chunks: dict
    complete: bool
    wall_s: float


def default_workers() -> int:
    """Worker processes of the embedded cluster: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@functools.lru_cache(maxsize=8)
def _worker_study(source_json: str):
    spec = study_from_mapping(json.loads(source_json), check_points=False)  # the client checked the points
    return spec, expand_design(spec)


def run_chunk(source_json: str, first: int, stop: int):
    """The task: measures of design points ``first .. stop - 1`` of the study given by its source (JSON).

    A worker builds the study and its design from the source once (cached per process), so a task's
    input is a few hundred bytes whatever the chunk size and the design is the client's, point for point.
    """
    spec, points = _worker_study(source_json)
    return measure_chunk(spec, points.iloc[first:stop].reset_index(drop=True))


def _versions() -> dict:
    from importlib import metadata

    out = {}
    for name in ("numpy", "scipy", "pandas", "pyarrow", "dask", "distributed"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:  # pragma: no cover
            out[name] = "not installed"
    try:
        import subprocess

        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=pathlib.Path(__file__).parent, capture_output=True,
                             text=True, timeout=5)
        out["git_revision"] = rev.stdout.strip() if rev.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):  # pragma: no cover
        out["git_revision"] = "unknown"
    return out


def study_metadata(spec: StudySpec) -> dict:
    """Source, SHA-256, versions and seeds of a study (what the table and manifest.json carry)."""
    seeds: dict = {}
    if spec.design.kind == "random":
        seeds["design_seed"] = spec.design.seed
    axis = next((a for a in spec.design.axes if a.name == "seed"), None)
    if axis is not None:
        seeds["noise_seeds"] = f"{axis.values[0]} .. {axis.values[-1]} ({len(axis.values)} values); each point's " \
                               "identification runs use rig seeds seed, seed + 1, seed + 2"
    return {"name": spec.name, "source": spec.source, "sha256": spec_digest(spec), "versions": _versions(),
            "seeds": seeds, "engine": spec.engine}


def _atomic_write(path: pathlib.Path, write: Callable[[str], None]) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's file is private; these are ordinary output files
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _prepare_folder(spec: StudySpec, out: pathlib.Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "chunks").mkdir(exist_ok=True)
    marker = out / "study.json"
    digest = spec_digest(spec)
    if marker.exists():
        try:
            held = json.loads(marker.read_text())
        except (OSError, ValueError):
            raise ConfigError(f"{marker} is unreadable; delete {out} or choose another --output-dir") from None
        if held.get("sha256") != digest:
            raise ConfigError(f"{out} holds another study ({held.get('name')!r}, sha256 "
                              f"{held.get('sha256', '')[:12]}); choose another --output-dir or delete it to start over")
        return
    _atomic_write(marker, lambda p: pathlib.Path(p).write_text(json.dumps(
        {"name": spec.name, "sha256": digest, "source": spec.source}, indent=1)))


def _chunk_path(out: pathlib.Path, index: int) -> pathlib.Path:
    return out / "chunks" / f"chunk_{index:05d}.parquet"


def _describe_points(points, first: int, stop: int) -> str:
    part = points.iloc[first:stop]
    ranges = []
    for col in part.columns[1:]:
        values = part[col]
        if values.dtype == object or str(values.dtype).startswith(("str", "string")):
            ranges.append(f"{col} in {{{', '.join(sorted(set(map(str, values))))}}}")
        else:
            ranges.append(f"{col} {values.min():.6g}..{values.max():.6g}")
    return f"points {first}..{stop - 1} ({'; '.join(ranges)})"


class _Progress:
    """One stderr line: chunks and points done, elapsed, ETA from the rate of this run."""

    def __init__(self, total_chunks: int, total_points: int, done_chunks: int, done_points: int, enabled: bool,
                 stream=None):
        self.total_chunks, self.total_points = total_chunks, total_points
        self.start_chunks, self.start_points = done_chunks, done_points
        self.chunks, self.points = done_chunks, done_points
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.t0 = time.monotonic()
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.last_print = -1.0

    def update(self, chunks: int = 0, points: int = 0) -> None:
        self.chunks += chunks
        self.points += points
        if not self.enabled:
            return
        elapsed = time.monotonic() - self.t0
        if not self.tty and elapsed - self.last_print < 10.0 and self.chunks < self.total_chunks:
            return
        self.last_print = elapsed
        new = self.points - self.start_points
        left = self.total_points - self.points
        eta = f"{left * elapsed / new:7.0f} s" if new > 0 else "      ?"
        width = 30
        filled = int(width * self.chunks / max(1, self.total_chunks))
        line = (f"[{'#' * filled}{'.' * (width - filled)}] {self.chunks}/{self.total_chunks} chunks, "
                f"{self.points}/{self.total_points} points, {elapsed:6.0f} s, ETA {eta}")
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _client(scheduler: str | None, workers: int | None):
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler), None  # connect timeout: Dask's distributed.comm.timeouts.connect
        except (OSError, TimeoutError, ValueError) as err:
            raise ConfigError(f"cannot reach the Dask scheduler at {scheduler!r} ({type(err).__name__}: {err}); "
                              "give the address of a running scheduler (tcp://HOST:8786) or leave --scheduler out "
                              "for the embedded cluster") from None
    n = workers or default_workers()
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=40)
    return Client(cluster), cluster


def run_study(spec: StudySpec, output_dir: str | os.PathLike, *, scheduler: str | None = None,
              workers: int | None = None, client=None, progress: bool = True, time_budget_s: float | None = None,
              log: Callable[[str], None] | None = None) -> StudyResult:
    """Run (or resume) ``spec`` into ``output_dir`` (module docstring).

    Parameters
    ----------
    scheduler : address of an existing Dask scheduler; None = an embedded LocalCluster
    workers : worker processes of the embedded cluster (default: the machine's cores)
    client : an existing ``distributed.Client`` to use as is (tests, notebooks); overrides both
    time_budget_s : stop submitting chunks after this wall time; running chunks finish and are kept,
        the rest is left for a later run of the same command (``complete`` is then False)
    log : where failure reports go (default: stderr)
    """
    from distributed import as_completed

    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    t0 = time.monotonic()
    out = pathlib.Path(output_dir)
    _prepare_folder(spec, out)
    points = expand_design(spec)
    chunks = spec.chunks(len(points))
    todo = [i for i in range(len(chunks)) if not _chunk_path(out, i).exists()]
    reused = len(chunks) - len(todo)
    bar = _Progress(len(chunks), len(points), reused, sum(len(chunks[i]) for i in range(len(chunks)) if i not in todo),
                    progress)
    failed: dict = {}
    computed = 0
    stopped = False
    own = None
    if todo:
        if client is None:
            client, own = _client(scheduler, workers)
        try:
            source = json.dumps(spec.source)  # key order kept: the axes' order is the grid's order
            attempt = {i: 0 for i in todo}

            def submit(i: int):
                c = chunks[i]
                return client.submit(run_chunk, source, c.start, c.stop, key=f"{spec.name}-chunk-{i}-try{attempt[i]}",
                                     pure=False)

            # Keep about two chunks per worker queued (workers may join or leave a real cluster): a
            # budget stop then leaves little running, and the scheduler never waits for the client.
            pending = list(todo)
            index_of: dict = {}
            in_flight: dict = {}
            cancelled: set = set()
            queue = as_completed()

            def top_up() -> None:
                target = 2 * max(1, len(client.nthreads()))
                while pending and len(index_of) < target:
                    j = pending.pop(0)
                    f = submit(j)
                    index_of[f.key] = j
                    in_flight[f.key] = f
                    queue.add(f)

            top_up()
            bar.update()
            for future in queue:
                i = index_of.pop(future.key)
                in_flight.pop(future.key, None)
                if future.key in cancelled:
                    continue
                c = chunks[i]
                try:
                    table = future.result()
                except Exception as err:  # noqa: BLE001 - any task failure is reported with its points
                    message = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
                    where = _describe_points(points, c.start, c.stop)
                    if attempt[i] == 0:
                        log(f"run_study: chunk {i} failed ({where}): {message}; retrying once")
                        attempt[i] += 1
                        f = submit(i)
                        index_of[f.key] = i
                        in_flight[f.key] = f
                        queue.add(f)
                    else:
                        log(f"run_study: chunk {i} failed again ({where}): {message}; left out")
                        failed[i] = {"points": [c.start, c.stop - 1], "where": where, "error": message}
                else:
                    _write_chunk(out, i, table)
                    computed += 1
                    bar.update(1, len(c))
                if not stopped and time_budget_s is not None and time.monotonic() - t0 > time_budget_s:
                    stopped = True
                    cancelled = _cancel_waiting(client, in_flight)
                    log(f"run_study: time budget of {time_budget_s:g} s reached; {len(pending) + len(cancelled)} "
                        "chunks left for the next run of the same command (running chunks finish; finished ones "
                        "are kept)")
                    pending = []
                top_up()
        finally:
            bar.close()
            if own is not None:
                client.close()
                own.close()
    if failed:
        _atomic_write(out / "failed_chunks.json", lambda p: pathlib.Path(p).write_text(json.dumps(failed, indent=1)))
    elif (out / "failed_chunks.json").exists():
        (out / "failed_chunks.json").unlink()
    done = [i for i in range(len(chunks)) if _chunk_path(out, i).exists()]
    complete = len(done) == len(chunks)
    results = _assemble(spec, out, points, chunks, done) if done else None
    return StudyResult(results, len(points), len(chunks), computed, reused, failed, complete, time.monotonic() - t0)


def _cancel_waiting(client, futures: dict) -> set:
    """Cancel the submitted chunks (key -> future) no worker has started (a budget stop); their keys."""
    try:
        running = {key for stacks in client.call_stack().values() for key in stacks}
    except Exception:  # noqa: BLE001 - without the call stacks every submitted chunk is left to finish
        return set()
    waiting = {key for key, f in futures.items() if key not in running and not f.done()}
    for key in waiting:
        futures[key].cancel()
    return waiting


def _write_chunk(out: pathlib.Path, index: int, table) -> None:
    _atomic_write(_chunk_path(out, index), lambda p: table.to_parquet(p, index=False))


def _assemble(spec: StudySpec, out: pathlib.Path, points, chunks: Sequence[range], done: Sequence[int]) -> pathlib.Path:
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = [pd.read_parquet(_chunk_path(out, i)) for i in done]
    measured = pd.concat(parts, ignore_index=True)
    table = points.merge(measured, on="point_id", how="right", validate="one_to_many")
    table = table.sort_values("point_id", kind="stable").reset_index(drop=True)
    meta = {**study_metadata(spec), "complete": len(done) == len(chunks), "chunks_done": len(done),
            "points_done": int(sum(len(chunks[i]) for i in done))}
    arrow = pa.Table.from_pandas(table, preserve_index=False)
    arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}), METADATA_KEY: json.dumps(meta).encode()})
    path = out / "results.parquet"
    _atomic_write(path, lambda p: pq.write_table(arrow, p))
    _atomic_write(out / "manifest.json", lambda p: pathlib.Path(p).write_text(json.dumps(
        {**meta, "points": len(points), "chunks": len(chunks), "rows": len(table)}, indent=1)))
    return path


def read_results(path: str | os.PathLike):
    """(table, metadata) of a study's ``results.parquet``."""
    import pandas as pd
    import pyarrow.parquet as pq

    path = pathlib.Path(path)
    if path.is_dir():
        path = path / "results.parquet"
    if not path.is_file():
        raise ConfigError(f"{path} does not exist; run the study first")
    meta = pq.read_schema(path).metadata or {}
    return pd.read_parquet(path), json.loads(meta.get(METADATA_KEY, b"{}"))
