"""Check a basin study's table against the census (the reference) on a seeded sample of its points.

Reads ``OUTPUT_DIR/results.parquet`` of an ``attractor_class`` study (default: the ``basin_17hz``
preset's), draws ``--sample`` of its points (seed ``--seed``), runs
:func:`tail_analysis.census.census` on them as one batch with the study's own plant, case and
simulation settings, and compares the class of every sampled point and the class fractions of the
sample. The study computed those points in chunks of 400 on Dask workers; the census here in one
process, in one batch: equal classes mean the map is the census's, whatever the chunking and scheduling.

Usage: ``source scripts/env.sh && python scripts/basin_census_check.py [out/studies/basin_17hz] [--sample 800]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tail_analysis.census import census
from tail_studies.runner import read_results
from tail_studies.spec import study_from_mapping


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("output_dir", nargs="?", default="out/studies/basin_17hz")
    p.add_argument("--sample", type=int, default=800)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    table, meta = read_results(args.output_dir)
    spec = study_from_mapping(meta["source"])
    rows = table.iloc[np.sort(np.random.default_rng(args.seed).choice(len(table), size=args.sample, replace=False))]
    s, v = spec.initial_strain_ue, spec.initial_velocity_ue_per_s
    states = np.column_stack([rows.get("right_strain_ue", s[0]), np.full(len(rows), v[0]),
                              rows.get("left_strain_ue", s[1]), np.full(len(rows), v[1])]).astype(float)
    t0 = time.perf_counter()
    reference = census(spec.plant(spec.plants[0][0]), spec.case, states, spec.simulation)
    wall = time.perf_counter() - t0
    kinds = np.array([reference.attractors[i].kind for i in reference.attractor_of])
    same = kinds == rows["attractor_class"].to_numpy()
    print(f"{spec.name}: {len(rows)} of {len(table)} points (seed {args.seed}), census in one batch in {wall:.0f} s")
    print(f"  same class at {same.sum()} of {len(rows)} points")
    for kind in sorted(set(kinds) | set(rows["attractor_class"])):
        print(f"  {kind:32s} census {100 * np.mean(kinds == kind):6.2f} %   "
              f"study {100 * np.mean(rows['attractor_class'] == kind):6.2f} %   "
              f"whole map {100 * np.mean(table['attractor_class'] == kind):6.2f} %")


if __name__ == "__main__":
    main()
