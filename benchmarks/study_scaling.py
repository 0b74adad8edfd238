"""Parameter-study scaling on Dask against the batch engine called directly, in one run.

One study -- a cubic-gain x excitation-level grid of fixed-duration closed-loop runs (parametric
resonance at 18 Hz, the measures of the ``cubic_gain_map`` preset; every chunk the same work) -- is
computed five ways, interleaved over ``--repeats`` rounds:

* ``direct``: :func:`tail_studies.measures.measure_chunk` on every chunk in turn, in this
  process (the batch engine over the chunk's points; no Dask, no files): the one-core baseline;
* ``dask 1 worker``, ``dask 2 workers``: :func:`tail_studies.runner.run_study` on an
  embedded ``LocalCluster`` of 1 and 2 worker processes (one thread each) into a fresh folder --
  everything the command does (task submission, result transfer, Parquet chunk files, the final table);
* ``dask 4 workers``: 4 worker processes on the same 2 cores, the stand-in for a cluster of several
  machines (README: how it maps onto a real one);
* ``dask 2 threads``: ``processes=False``, 2 workers in this process (the GIL serialises them: what
  the in-process cluster of the tests costs).

Wall times exclude starting the cluster (reported apart: a real cluster is started once). Ratios:
the Dask path's overhead over ``direct`` on one core (target < 10 %), and the speedup of 2 workers
over 1 (2 cores: close to 2x when nothing else runs). The tables of all runs are checked identical.

CPU seconds too, because a shared machine makes wall times noisy: ``direct`` is this process's CPU
time; a Dask run is the CPU time of every worker process over the study (``client.run(time.process_time)``
before and after) plus this process's (client and scheduler). ``cpu overhead`` is the Dask path's CPU
over direct's, and ``speedup bound`` is 1 worker's CPU over the busiest worker's CPU with 2 workers:
the speedup two free cores would give (the scheduling latency aside).

Usage: ``source scripts/env.sh && python benchmarks/study_scaling.py [--chunks 8] [--points-per-chunk 50]
[--settle-s 8] [--repeats 2]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

CONFIGS = (("dask 1 worker", 1, True), ("dask 2 workers", 2, True), ("dask 4 workers", 4, True),
           ("dask 2 threads", 2, False))


def study(chunks: int, per_chunk: int, settle_s: float):
    from tail_studies.spec import study_from_mapping

    gains = max(1, (chunks * per_chunk) // 10)
    return study_from_mapping({
        "name": "scaling", "case": {"case": "parametric_cubic", "frequency_hz": 18.0, "amplitude_g": 3.0},
        "design": {"kind": "grid", "axes": {"gain": {"from": 1e-6, "to": 1e-3, "points": gains, "spacing": "log"},
                                            "amplitude_g": {"from": 2.0, "to": 4.0, "points": 10}}},
        "measures": ["steady_amplitude", "suppression", "peak_voltage", "mean_power"],
        "run": {"settle_s": settle_s, "measure_s": 2.0}, "chunk_points": per_chunk})


def direct(spec):
    import pandas as pd

    from tail_studies.measures import measure_chunk
    from tail_studies.spec import expand_design

    points = expand_design(spec)
    t0, c0 = time.perf_counter(), time.process_time()
    parts = [measure_chunk(spec, points.iloc[c.start:c.stop].reset_index(drop=True))
             for c in spec.chunks(len(points))]
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return wall, cpu, cpu, points.merge(pd.concat(parts, ignore_index=True), on="point_id")


def on_dask(spec, workers: int, processes: bool):
    from distributed import Client, LocalCluster

    from tail_studies.runner import read_results, run_study

    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes, dashboard_address=":0",
                      silence_logs=40) as cluster, Client(cluster) as client:
        client.wait_for_workers(workers)
        # Imports are start-up (a long study pays them once per worker).
        client.run(lambda: [__import__(m) for m in ("tail_studies.runner", "tail_controllers.settings",
                                                    "pyarrow.parquet")])
        started = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as out:
            before = client.run(time.process_time)
            t1, c1 = time.perf_counter(), time.process_time()
            result = run_study(spec, out, client=client, progress=False)
            wall, own = time.perf_counter() - t1, time.process_time() - c1
            after = client.run(time.process_time)
            table, _ = read_results(result.results_path)
    if processes:
        workers_cpu = [after[w] - before[w] for w in after]
        cpu = own + sum(workers_cpu)
    else:  # in-process workers: their CPU is this process's
        workers_cpu, cpu = [own], own
    return wall, cpu, max(workers_cpu), started, table


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--chunks", type=int, default=8)
    p.add_argument("--points-per-chunk", type=int, default=50)
    p.add_argument("--settle-s", type=float, default=8.0)
    p.add_argument("--repeats", type=int, default=2)
    args = p.parse_args()
    import pandas as pd

    spec = study(args.chunks, args.points_per_chunk, args.settle_s)
    n = len(__import__("tail_studies.spec", fromlist=["expand_design"]).expand_design(spec))
    print(f"study: {n} points in {len(spec.chunks(n))} chunks of {spec.chunk_points}, "
          f"{args.settle_s + 2.0:g} s simulated each (+ open-loop twins); load before: {os.getloadavg()[0]:.2f}")
    walls: dict = {"direct": []}
    cpus: dict = {"direct": []}
    busiest: dict = {"direct": []}
    starts: dict = {}
    reference = None
    for r in range(args.repeats):
        wall, cpu, top, table = direct(spec)
        walls["direct"].append(wall)
        cpus["direct"].append(cpu)
        busiest["direct"].append(top)
        reference = table if reference is None else reference
        for name, workers, processes in CONFIGS:
            wall, cpu, top, started, table = on_dask(spec, workers, processes)
            walls.setdefault(name, []).append(wall)
            cpus.setdefault(name, []).append(cpu)
            busiest.setdefault(name, []).append(top)
            starts.setdefault(name, []).append(started)
            pd.testing.assert_frame_equal(table, reference, check_exact=True)
        print(f"round {r + 1}: " + ", ".join(f"{k} {v[-1]:.1f} s" for k, v in walls.items()) +
              f" (load {os.getloadavg()[0]:.2f})")
    med = {k: statistics.median(v) for k, v in walls.items()}
    cpu = {k: statistics.median(v) for k, v in cpus.items()}
    top = {k: statistics.median(v) for k, v in busiest.items()}
    print()
    print(f"| configuration | wall (s), median of {args.repeats} | runs | CPU (s), all processes | busiest worker "
          "CPU (s) | cluster start (s) |")
    print("|---|---|---|---|---|---|")
    for k, v in walls.items():
        start = f"{statistics.median(starts[k]):.1f}" if k in starts else "-"
        print(f"| {k} | {med[k]:.1f} | {', '.join(f'{x:.1f}' for x in v)} | {cpu[k]:.1f} | {top[k]:.1f} | {start} |")
    print()
    wall_overhead = 100 * (med["dask 1 worker"] / med["direct"] - 1)
    cpu_overhead = 100 * (cpu["dask 1 worker"] / cpu["direct"] - 1)
    print(f"Dask overhead on one core (1 worker / direct - 1): wall {wall_overhead:+.1f} %, CPU {cpu_overhead:+.1f} %")
    print(f"speedup 2 workers over 1, wall: {med['dask 1 worker'] / med['dask 2 workers']:.2f}x; 4 workers over 1: "
          f"{med['dask 1 worker'] / med['dask 4 workers']:.2f}x")
    bound2, bound4 = (top["dask 1 worker"] / top[k] for k in ("dask 2 workers", "dask 4 workers"))
    print(f"speedup bound on free cores (1 worker's CPU / busiest worker's CPU): 2 workers {bound2:.2f}x, "
          f"4 workers {bound4:.2f}x")
    print(f"every run's table identical to the direct one: yes; load after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
