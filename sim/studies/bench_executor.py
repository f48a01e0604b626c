"""`make bench`: the studies' executor, process pool against Dask's LocalCluster.

Walks the same basin section (a dense 12 x 12 grid around the fixed point, no refinement)
on the process pool and on a LocalCluster of as many workers, alternately (pool, cluster,
pool, cluster, pool: the machine may be shared, so each cluster run is compared with the pool
runs beside it), and prints wall time, walks per CPU second, the cluster's time against the
pool's, whether the results are identical,
and what stopping a walk once its outcome is decided saves against walking every start for
its full `max_strides`.
"""
from __future__ import annotations

import statistics
import time

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.sim.studies.basin import Section, fixed_point, map_section, walk_from
from maxloop.sim.studies.executor import Executor, Identity, default_jobs

GRID = 12
STRIDES = 10
ROUNDS = 2                       # cluster runs, each between two pool runs


def _run(doc, source, section, fixed, jobs, scheduler):
    results: dict = {}
    with Executor(jobs, scheduler, Identity.of(source)) as ex:
        def stream(keyed):
            got = ex.stream(walk_from, keyed)
            results.update(got)
            return got

        t0 = time.perf_counter()
        res = map_section(doc, source, section, fixed, max_strides=STRIDES, stream=stream)
        wall = time.perf_counter() - t0
    cpu = sum(r["cpu_s"] for r in results.values())
    clean = {k: {n: v for n, v in r.items() if n != "cpu_s"} for k, r in results.items()}
    return wall, cpu, clean, res


def main() -> None:
    source = str(DEFAULT_PARAMS_PATH)
    doc = read_toml(source)
    fixed = fixed_point(doc, source)
    section = Section((0.40, 0.70), (0.4, 2.2), GRID, GRID, (fixed.stance_rate_rad_s,), coarse=GRID)
    jobs = default_jobs()
    print(f"basin section {GRID} x {GRID} (every start walked), {jobs} workers")
    runs = []
    # pool, cluster, pool, cluster, pool: each cluster run against the two pool runs beside it,
    # so that load from elsewhere on a shared machine falls on both sides of every ratio
    order = (("process pool", None), ("Dask LocalCluster", "local")) * ROUNDS + (("process pool", None),)
    for name, scheduler in order:
        wall, cpu, clean, res = _run(doc, source, section, fixed, jobs, scheduler)
        runs.append((name, wall, cpu, clean))
        print(f"  {name:18s} wall {wall:6.1f} s   cpu {cpu:6.1f} s   {len(clean) / cpu:5.1f} walks per CPU second")
    wall_ratios = [runs[i][1] / (0.5 * (runs[i - 1][1] + runs[i + 1][1])) for i in range(1, len(runs), 2)]
    cpu_ratios = [runs[i][2] / (0.5 * (runs[i - 1][2] + runs[i + 1][2])) for i in range(1, len(runs), 2)]
    print(f"  LocalCluster / pool, each cluster run against the pool runs beside it: wall time "
          + " ".join(f"{r:.2f}" for r in wall_ratios) + f" (median {statistics.median(wall_ratios):.2f}), "
          "CPU per walk " + " ".join(f"{r:.2f}" for r in cpu_ratios)
          + f" (median {statistics.median(cpu_ratios):.2f}; target <= 1.10)")
    print("  (wall times swing with other load on a shared machine; CPU per walk less so)")
    print(f"  identical results: {all(r[3] == runs[0][3] for r in runs)}")
    walked = list(runs[0][3].values())
    sim = sum(r["simulated_s"] for r in walked) / len(walked)
    stride_s = 2.0 / 1.21            # two steps of the default walker (README: 1.21 Hz)
    print(f"  early stop: {sim:.1f} simulated s per walk against {STRIDES * stride_s:.1f} s for "
          f"{STRIDES} strides: {STRIDES * stride_s / sim:.1f}x fewer")


if __name__ == "__main__":
    main()
