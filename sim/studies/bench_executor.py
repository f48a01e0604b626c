"""`make bench`: the studies' executor, process pool against Dask's LocalCluster.

Walks the same basin section (a dense 12 x 12 grid around the fixed point, no refinement)
on the process pool, on a LocalCluster of as many workers, and on the pool again (the
machine may be shared: the two pool runs bracket the cluster's), and prints wall time, walks
per CPU second, the cluster's time against the pool's, whether the results are identical,
and what stopping a walk once its outcome is decided saves against walking every start for
its full `max_strides`.
"""
from __future__ import annotations

import time

from core.config import DEFAULT_PARAMS_PATH, read_toml
from sim.studies.basin import Section, fixed_point, map_section, walk_from
from sim.studies.executor import Executor, Identity, default_jobs

GRID = 12
STRIDES = 10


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
    for name, scheduler in (("process pool", None), ("Dask LocalCluster", "local"), ("process pool", None)):
        wall, cpu, clean, res = _run(doc, source, section, fixed, jobs, scheduler)
        runs.append((name, wall, cpu, clean))
        print(f"  {name:18s} wall {wall:6.1f} s   cpu {cpu:6.1f} s   {len(clean) / cpu:5.1f} walks per CPU second")
    pool_wall = 0.5 * (runs[0][1] + runs[2][1])
    pool_cpu = 0.5 * (runs[0][2] + runs[2][2])
    print(f"  LocalCluster / pool wall time: {runs[1][1] / pool_wall:.2f}   CPU per walk: "
          f"{runs[1][2] / pool_cpu:.2f}  (wall times swing with other load on a shared machine; "
          "CPU per walk does not)")
    print(f"  identical results: {runs[0][3] == runs[1][3] == runs[2][3]}")
    walked = list(runs[0][3].values())
    sim = sum(r["simulated_s"] for r in walked) / len(walked)
    stride_s = 2.0 / 1.05            # two steps of the default walker (README: 1.05 Hz)
    print(f"  early stop: {sim:.1f} simulated s per walk against {STRIDES * stride_s:.1f} s for "
          f"{STRIDES} strides: {STRIDES * stride_s / sim:.1f}x fewer")


if __name__ == "__main__":
    main()
