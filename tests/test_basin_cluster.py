"""The studies on Dask (the `cluster` extra, installed by make venv): a LocalCluster gives the
same walks as the process pool, and refuses a worker with another firmware library."""
from __future__ import annotations

import shutil

import pytest

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import MachineError
from maxloop.sim.studies.basin import StartSpec, fixed_point, walk_from
from maxloop.sim.studies.endstate import EndState
from maxloop.sim.studies.executor import Executor, Identity

DOC = read_toml(DEFAULT_PARAMS_PATH)
SOURCE = str(DEFAULT_PARAMS_PATH)


def _without_times(results: dict) -> dict:
    return {k: {n: v for n, v in r.items() if n != "cpu_s"} for k, r in results.items()}


def test_local_cluster_walks_exactly_as_the_process_pool():
    fixed = fixed_point(DOC, SOURCE, seconds=16.0)
    starts = [(0.45, 0.7), (fixed.interleg_rad, fixed.body_rate_rad_s), (0.75, 0.3), (0.35, 2.4)]
    keyed = [(f"0:{n}:0", StartSpec(DOC, SOURCE, EndState(phi, psid, fixed.stance_rate_rad_s,
                                                           fixed.p_front_mpa, fixed.p_back_mpa),
                                    fixed, max_strides=3))
             for n, (phi, psid) in enumerate(starts)]
    ident = Identity.of(DEFAULT_PARAMS_PATH)
    with Executor(2, identity=ident) as pool:
        by_pool = pool.stream(walk_from, keyed)
    with Executor(2, "local", identity=ident) as dask:
        assert dask.kind == "Dask LocalCluster"
        by_dask = dask.stream(walk_from, keyed)
        ordered = list(dask.map(abs, [-3, 2, -1]))
    assert _without_times(by_dask) == _without_times(by_pool)
    assert {r["outcome"] for r in by_pool.values()} >= {"walks", "falls_backward"}
    assert ordered == [3, 2, 1]


def test_local_cluster_refuses_a_worker_with_another_library(tmp_path):
    from maxloop.firmware.firmware import LIBRARY_PATH
    lib = tmp_path / "libmaxloop.so"
    shutil.copyfile(LIBRARY_PATH, lib)
    ident = Identity.of(DEFAULT_PARAMS_PATH, library=lib)
    lib.write_bytes(lib.read_bytes()[:-1])                      # not the client's any more
    with pytest.raises(MachineError, match="refused.*firmware library"):
        with Executor(1, "local", identity=ident):
            pass                                     # refused as it connects, before any walk


def test_basin_command_on_a_local_cluster_writes_the_pool_s_files(tmp_path):
    from maxloop.host.cli import main
    small = ["basin", "--grid", "4", "--coarse", "2", "--strides", "2", "--interleg", "0.4", "0.7",
             "--body-rate", "0.3", "2.0", "--no-plots"]
    assert main(small + ["--jobs", "2", "--out", str(tmp_path / "pool")]) == 0
    assert main(small + ["--jobs", "2", "--scheduler", "local", "--out", str(tmp_path / "dask")]) == 0
    for name in ("basin.csv", "basin.json"):
        assert (tmp_path / "dask" / name).read_bytes() == (tmp_path / "pool" / name).read_bytes()


def test_sweep_and_stability_on_a_local_cluster_equal_the_pool(tmp_path):
    """The one executor serves every study: a sweep and a stability estimate on a LocalCluster
    give the pool's rows and multipliers, to the last digit."""
    import json

    from maxloop.host.cli import main
    sweep = ["sweep", "--set", "body.com_forward_m=0,0.002", "--seconds", "4", "--no-plots", "--jobs", "2"]
    assert main(sweep + ["--out", str(tmp_path / "sp"), "--json", str(tmp_path / "sp.json")]) == 0
    assert main(sweep + ["--scheduler", "local", "--out", str(tmp_path / "sd"),
                         "--json", str(tmp_path / "sd.json")]) == 0
    assert (tmp_path / "sp" / "sweep.csv").read_bytes() == (tmp_path / "sd" / "sweep.csv").read_bytes()
    stab = ["stability", "--launches", "6", "--seconds", "16", "--no-plots", "--jobs", "2"]
    codes = [main(stab + extra + ["--out", str(tmp_path / d), "--json", str(tmp_path / f"{d}.json")])
             for d, extra in (("tp", []), ("td", ["--scheduler", "local"]))]
    assert codes[0] == codes[1]
    a, b = (json.loads((tmp_path / f"{d}.json").read_text()) for d in ("tp", "td"))
    assert a["sections"] == b["sections"] and a["launches"] == b["launches"]


def test_sweep_refuses_a_scheduler_it_cannot_reach():
    from maxloop.host.cli import main
    assert main(["sweep", "--set", "body.com_forward_m=0", "--seconds", "2", "--scheduler", "nonsense"]) == 2


def _negate(x: int) -> int:
    return -x


def test_a_dask_study_walks_in_batches_and_streams_every_result_to_its_store(tmp_path):
    """Batches of walks per Dask task (dask_batch_size): every key once, in the store, the same
    results as the pool; a second run with the same store walks nothing again."""
    from maxloop.sim.studies.executor import BATCH_MAX, ResultStore, dask_batch_size

    keyed = [(str(i), i) for i in range(70)]
    assert dask_batch_size(70, 2) == BATCH_MAX > 1 and dask_batch_size(10, 2) == 1
    with Executor(2) as pool:
        by_pool = pool.stream(_negate, keyed)
    seen: list[int] = []
    with ResultStore(tmp_path / "walks.jsonl", {"study": "test"}) as store, \
            Executor(2, "local") as dask:
        by_dask = dask.stream(_negate, keyed, store=store, progress=lambda done, total: seen.append(done))
    assert by_dask == by_pool == {str(i): -i for i in range(70)}
    assert seen[-1] == 70 and seen == sorted(seen)
    with ResultStore(tmp_path / "walks.jsonl", {"study": "test"}) as store:
        assert store.results == by_pool
        with Executor(2, "local") as dask:
            assert dask.stream(_negate, keyed, store=store) == by_pool
