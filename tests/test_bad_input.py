"""Bad input, every command: one message naming cause and fix, exit 2, no traceback, no hang
(issue 16's list, each a regression test), and a property-based fuzz of the parsers."""
from __future__ import annotations

import copy
import json
import shutil
import string

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.core.errors import UserError
from maxloop.host.cli import main

DOC = read_toml(DEFAULT_PARAMS_PATH)


def _run(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize("argv, words", [
    (["sim", "--seed", "-1"], "--seed -1"),
    (["sim", "--floor", "random:1:nan"], "random:1:nan"),
    (["sim", "--floor", "step:nan:0.01"], "step:nan:0.01"),
    (["sim", "--floor", "step:3:5"], "outside"),              # a 5 m step: no floor a leg could meet
    (["sim", "--serve-pty", "--reader-timeout", "nan"], "--reader-timeout"),
    (["sim", "--steps", "1000000000000"], "--steps"),
    (["sim", "--fast"], "--serve-pty"),
    (["sim", "--inject", "push:j=nan"], "push:j=nan"),
    (["sweep", "--set", "body.mass_kg=1:2:1000000000"], "COUNT"),
    (["pointmass", "cycle", "--set", "hip_spring=nan"], "hip_spring nan"),
    (["pointmass", "sweep-k", "--step", "nan"], "--step nan"),
    (["pointmass", "sweep-k", "--step", "0"], "--step 0 is not a step"),
    (["sim", "--params", "/dev/zero"], "is a device, not a file"),
    (["sim", "--params", "/tmp"], "is a directory"),
    (["pointmass", "basin", "--cells", "100000"], "--cells"),
    (["sim", "--launch", "sideways"], "no such launch"),
    (["sim", "--launch", "end-state:0.55,-1"], "not three numbers"),
    (["sim", "--launch", "end-state:0.55,x,1"], "not three numbers"),
    (["sim", "--launch", "end-state:0.55,nan,1"], "finite"),
    (["sim", "--launch", "end-state:2,-0.6,1"], "not an end state"),
    (["sim", "--launch", "end-state:0.55,-60,1"], "10 rad/s"),
])
def test_a_bad_option_is_one_message(argv, words, tmp_path, capsys):
    code, err = _run([*argv, *(["--out", str(tmp_path / "o")] if argv[0] in ("sim", "sweep") else [])], capsys)
    assert code == 2, err
    assert words in err and "fix:" in err and "Traceback" not in err




def _write_toml(path, doc) -> None:
    def value(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = []

    def table(name, t):
        scalars = {k: v for k, v in t.items() if not isinstance(v, dict)}
        if name:
            lines.append(f"[{name}]")
        lines.extend(f"{json.dumps(k) if '.' in k else k} = {value(v)}" for k, v in scalars.items())
        for k, v in t.items():
            if isinstance(v, dict):
                table(f"{name}.{k}" if name else k, v)

    table("", doc)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["body"].update(masss_kg=d["body"].pop("mass_kg")), "did you mean 'masss_kg' -> 'mass_kg'"),
    (lambda d: d.update(latchh=d.pop("latch")), "'latchh' -> 'latch'"),
    (lambda d: d["body"].update(mass_kg=1e300), "mass_kg = 1e+300 is not a figure of a walking robot"),
    (lambda d: d["body"].update(mass_kg=500.0), "mass_kg must be in (0, 100], got 500"),
    (lambda d: d["physics"].update(gravity_m_s2=0.0), "gravity_m_s2 must be in [0.1, 30], got 0"),
    (lambda d: d["sensors_model"]["encoder"].update(counts_per_rev=10**12),
     "counts_per_rev = 1000000000000 is not a figure"),
    (lambda d: d["sensors_model"]["encoder"].update(counts_per_rev=10**6), "counts_per_rev must be in [4, 65536]"),
    (lambda d: d["thigh"].update(inertia_kgm2=5e3), "inertia_kgm2 must be in (0, 10]"),
    (lambda d: d["shank"].update(length_m=0.0), "length_m must be in (0, 5]"),
    (lambda d: d["body"].update(com_forward_m=3.0), "com_forward_m must be in [-1, 1]"),
    (lambda d: d["chain"].update(straight_stiffness_nm_rad=1e300), "not a figure of a walking robot"),
    (lambda d: d["gas"].update(dead_volum_cm3=1.0), "[gas] has unknown key"),
    (lambda d: d["energy"].update(co2_per_stepp_mg=1.0), "[energy] has unknown key"),
])
def test_a_bad_parameter_file_is_one_message(edit, words, tmp_path, capsys):
    doc = copy.deepcopy(DOC)
    edit(doc)
    path = tmp_path / "bad.toml"
    _write_toml(path, doc)
    code, err = _run(["sim", "--seconds", "1", "--params", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2, err
    assert words in err and "fix:" in err and "Traceback" not in err


def test_a_fifo_or_a_huge_file_as_params_is_refused_at_once(tmp_path, capsys):
    """Nothing waits on a FIFO's writer, nothing reads a file larger than a parameter file."""
    import os
    import time
    fifo = tmp_path / "params.fifo"
    os.mkfifo(fifo)
    t0 = time.monotonic()
    code, err = _run(["sim", "--seconds", "1", "--params", str(fifo), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "is a FIFO" in err and "fix:" in err
    assert time.monotonic() - t0 < 30
    huge = tmp_path / "huge.toml"
    with open(huge, "wb") as fh:
        fh.truncate(8 << 20)                     # 8 MiB of nothing: no parameter file is this
    code, err = _run(["sim", "--seconds", "1", "--params", str(huge), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "more than a parameter file" in err


def test_the_written_default_file_itself_walks(tmp_path, capsys):
    """The helper above writes a loadable file: the refusals are the edits', not its."""
    path = tmp_path / "same.toml"
    _write_toml(path, copy.deepcopy(DOC))
    code, err = _run(["sim", "--seconds", "1", "--params", str(path), "--no-plots",
                      "--out", str(tmp_path / "o")], capsys)
    assert code == 0, err


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "r"
    assert main(["sim", "--seconds", "3", "--no-plots", "--out", str(out)]) == 0
    return out


def _damaged(sim_run, tmp_path, name, damage):
    copy_dir = tmp_path / name
    shutil.copytree(sim_run, copy_dir)
    damage(copy_dir)
    return copy_dir


NEEDED = ("t_s", "tick_ms", "interleg_rad", "inner_knee_rad", "outer_knee_rad", "body_rate_rad_s")


def _columns(d):
    from maxloop.sim.loop.trace import DiskColumns
    cols = DiskColumns(d / "truth")
    return {k: np.asarray(cols[k]) for k in cols}


def _truth(d, **columns):
    """The run's truth/ replaced by these columns, written as maxloop sim writes them."""
    from maxloop.sim.loop.trace import save_truth
    save_truth(d / "truth", columns)


def _npz(d):
    """The run's truth as an older maxloop wrote it: truth.npz."""
    cols = _columns(d)
    shutil.rmtree(d / "truth")
    np.savez(d / "truth.npz", **cols)


def _edit_run_json(**changes):
    def damage(d):
        meta = json.loads((d / "run.json").read_text())
        meta.update(changes)
        (d / "run.json").write_text(json.dumps(meta))
    return damage


@pytest.mark.parametrize("name, damage, words", [
    ("header", lambda d: (d / "truth" / "t_s.npy").write_bytes(b"\x93NUMPY junk"), "cannot read truth column"),
    ("empty", lambda d: (d / "truth" / "t_s.npy").write_bytes(b""), "cannot read truth column"),
    ("list", lambda d: (d / "truth" / "columns.json").write_text("[1, 2]"), "column list"),
    ("columns", lambda d: _truth(d, t_s=np.arange(3.0)), "lacks"),
    ("zero_rows", lambda d: _truth(d, **{k: v[:0] for k, v in _columns(d).items()}), "no rows"),
    ("nan_ticks", lambda d: _truth(d, **{**_columns(d), "tick_ms": np.full(len(_columns(d)["t_s"]), np.nan)}),
     "tick_ms is not finite"),
    ("falling", lambda d: _truth(d, **{**_columns(d), "t_s": _columns(d)["t_s"][::-1].copy()}), "t_s is not"),
    ("two_d", lambda d: np.save(d / "truth" / "t_s.npy", np.zeros((4, 2))), "not a 1-D column"),
    ("text", lambda d: np.save(d / "truth" / "tick_ms.npy", np.array(["a", "b"])), "not a 1-D column"),
    ("npz_ragged", lambda d: (shutil.rmtree(d / "truth"), np.savez(
        d / "truth.npz", **{**{k: np.zeros(3) for k in NEEDED}, "t_s": np.zeros(5)})), "ragged"),
    ("npz_cut", lambda d: (_npz(d), (d / "truth.npz").write_bytes((d / "truth.npz").read_bytes()[:1000])),
     "cannot read truth"),
    ("run_json_text", lambda d: (d / "run.json").write_text("not json"), "run.json"),
    ("counts0", _edit_run_json(encoder_counts_per_rev=0), "encoder_counts_per_rev"),
    ("zero", _edit_run_json(encoder_zero_rad=[1]), "encoder_zero_rad"),
    ("gyro", _edit_run_json(gyro="x"), "gyro"),
    ("logjson", lambda d: (d / "log.json").write_bytes(b"\xff\xfe{"), "log.json"),
])
def test_a_damaged_run_directory_is_one_message(sim_run, tmp_path, name, damage, words, capsys):
    d = _damaged(sim_run, tmp_path, name, damage)
    code, err = _run(["replay", str(d), "--out", str(tmp_path / "replayed")], capsys)
    assert code == 2, err
    assert words in err and "fix:" in err and "Traceback" not in err


def test_a_point_mass_sweep_from_the_file_s_own_value_walks(capsys):
    code, err = _run(["pointmass", "sweep", "--param", "hip_spring", "--from", "0.4", "--to", "0.42",
                      "--steps", "2"], capsys)
    assert code == 0, err


# ---- property-based fuzz: the parsers return or raise UserError, nothing else ---------------

TEXT = st.text(alphabet=string.ascii_letters + string.digits + ":=,.-+_ eEnaif", max_size=40)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=TEXT)
def test_fuzz_option_parsers(spec):
    from maxloop.sim.plant.floor import Floor
    from maxloop.host.gate import parse_requirements
    from maxloop.sim.loop.faults import parse_fault
    from maxloop.sim.studies.sweep import parse_axis

    for parse in (Floor.parse, parse_fault, parse_axis, lambda s: parse_requirements([s])):
        try:
            parse(spec)
        except UserError:
            pass


@pytest.mark.parametrize("key, value, words", [
    ("muscles_per_valve", float("inf"), "not a number"),      # int(inf) overflowed: a traceback
    ("cylinders_per_valve", float("nan"), "not a number"),
    ("muscles_per_valve", 0, "1 or more"),
    ("dead_volume_cm3", float("inf"), "not a finite number"),
    ("temperature_k", float("nan"), "not a finite number"),
])
def test_a_gas_figure_that_is_no_finite_number_is_one_clear_error(key, value, words):
    """Found by the fuzz test below (muscles_per_valve = inf: an OverflowError)."""
    from maxloop.sim.plant.gas import gas_params_of
    from maxloop.sim.plant.params import params_from_mapping

    doc = copy.deepcopy(DOC)
    doc["gas"][key] = value
    with pytest.raises(UserError, match=words):
        gas_params_of(params_from_mapping(doc, "bad.toml"))


VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30),
                   st.text(max_size=5), st.booleans(), st.lists(st.integers(), max_size=3))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(section=st.sampled_from(sorted(k for k, v in DOC.items() if isinstance(v, dict))),
       data=st.data(), value=VALUES, extra=st.booleans())
def test_fuzz_parameter_file_loaders(section, data, value, extra):
    """One key of the default file changed to anything (or one key added): every loader
    either takes it or refuses it with a UserError."""
    from maxloop.sim.loop.config import loop_config_from_dict
    from maxloop.sim.plant.gas import gas_params_of
    from maxloop.sim.plant.params import params_from_mapping

    doc = copy.deepcopy(DOC)
    table = doc[section]
    keys = [k for k, v in table.items() if not isinstance(v, dict)]
    if extra or not keys:
        table[data.draw(st.text(alphabet=string.ascii_lowercase + "_", min_size=1, max_size=12))] = value
    else:
        table[data.draw(st.sampled_from(keys))] = value
    try:
        params = params_from_mapping(doc, "fuzz.toml")
        loop_config_from_dict(doc, "fuzz.toml")
        gas_params_of(params)
    except UserError:
        pass


# ---- fuzz of the run directory: every reader returns or raises UserError, nothing else ------

COLUMN = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6).map(lambda v: np.array(v, dtype=float)),
    st.lists(st.integers(-2**40, 2**40), max_size=6).map(lambda v: np.array(v, dtype=np.int64)),
    st.lists(st.text(max_size=3), min_size=1, max_size=4).map(np.array),
    st.lists(st.booleans(), max_size=4).map(np.array),
    st.integers(0, 3).map(lambda n: np.zeros((n, 2))),
)
JSONISH = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                                 st.floats(allow_nan=False), st.text(max_size=4)),
                       lambda inner: st.one_of(st.lists(inner, max_size=3),
                                               st.dictionaries(st.text(max_size=4), inner, max_size=3)),
                       max_leaves=8)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(columns=st.dictionaries(st.sampled_from(NEEDED + ("valves", "x")), COLUMN, max_size=7),
       meta_edit=st.dictionaries(st.sampled_from(["encoder_counts_per_rev", "encoder_zero_rad", "gyro",
                                                  "firmware_params", "complete", "seed"]),
                                 JSONISH, max_size=3),
       telemetry=st.one_of(st.binary(max_size=300), st.just(b"keep")), steps=st.binary(max_size=200), header_cut=st.integers(0, 140))
def test_fuzz_run_directory_readers(sim_run, tmp_path_factory, columns, meta_edit, telemetry, steps,
                                    header_cut):
    """A run directory with random truth columns (any dtype, 2-D, text, NaN, ragged, none),
    a run.json with random values, random telemetry and steps.csv bytes, a column file cut
    anywhere: the replay's, compare's and load_truth's readers return or raise UserError."""
    from maxloop.core.errors import UserError
    from maxloop.host.compare import load_run
    from maxloop.host.replay import load_recording
    from maxloop.host.sim_truth import load_truth as load_sim_truth
    from maxloop.sim.loop.trace import load_truth

    d = tmp_path_factory.mktemp("fuzz") / "run"
    shutil.copytree(sim_run, d)
    shutil.rmtree(d / "truth")
    (d / "truth").mkdir()
    spec = {name: {"dtype": col.dtype.str} for name, col in columns.items()}
    (d / "truth" / "columns.json").write_text(json.dumps({"columns": spec}))
    for name, col in columns.items():
        np.save(d / "truth" / f"{name}.npy", col)
    if columns:
        first = d / "truth" / f"{next(iter(columns))}.npy"
        first.write_bytes(first.read_bytes()[:header_cut] if header_cut < 140 else first.read_bytes())
    meta = json.loads((d / "run.json").read_text())
    meta.update(meta_edit)
    (d / "run.json").write_text(json.dumps(meta))
    if telemetry != b"keep":                  # half the time the run's own telemetry
        (d / "telemetry.bin").write_bytes(telemetry)
    (d / "steps.csv").write_bytes(steps)
    def replay_figures():          # what `maxloop replay` computes, without its plot
        from maxloop.host.replay import summarize
        from maxloop.host.units import load_units
        traces, stats = load_recording(d)
        summarize(traces, stats)
        truth = load_sim_truth(d)
        truth.compare(traces, truth.units(load_units(None)))

    for read in (lambda: load_truth(d), lambda: load_sim_truth(d), lambda: load_recording(d),
                 lambda: load_run(d), replay_figures):
        try:
            read()
        except UserError:
            pass


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(NEEDED), column=COLUMN, rows=st.one_of(st.none(), st.integers(0, 40)))
def test_fuzz_one_truth_column_of_a_real_run(sim_run, tmp_path_factory, name, column, rows):
    """The run's own truth with one column replaced by anything, or every column cut to a few
    rows: the replay's figures come out or the error is a UserError."""
    from maxloop.core.errors import UserError
    from maxloop.host.replay import load_recording, summarize
    from maxloop.host.sim_truth import load_truth as load_sim_truth
    from maxloop.host.units import load_units

    d = tmp_path_factory.mktemp("fuzz1") / "run"
    shutil.copytree(sim_run, d)
    cols = _columns(d)
    if rows is None:
        cols[name] = column
        spec = {k: {"dtype": c.dtype.str} for k, c in cols.items()}
        (d / "truth" / "columns.json").write_text(json.dumps({"columns": spec}))
        np.save(d / "truth" / f"{name}.npy", column)
    else:
        _truth(d, **{k: c[:rows] for k, c in cols.items()})
    try:
        traces, stats = load_recording(d)
        summarize(traces, stats)
        truth = load_sim_truth(d)
        truth.compare(traces, truth.units(load_units(None)))
    except UserError:
        pass


def test_a_damaged_last_tick_does_not_blow_up_the_replay(sim_run, tmp_path, capsys):
    """A trace whose last tick_ms reads 2^40 (found by the fuzz: the replay once listed every
    20th tick up to it, 5e10 of them, and was killed for memory)."""
    d = _damaged(sim_run, tmp_path, "tick", lambda d: None)
    cols = _columns(d)
    cols["tick_ms"] = cols["tick_ms"].copy()
    cols["tick_ms"][-1] = 2 ** 40
    _truth(d, **cols)
    code, err = _run(["replay", str(d), "--out", str(tmp_path / "replayed"), "--json",
                      str(tmp_path / "r.json")], capsys)
    assert code == 0, err
    comparison = json.loads((tmp_path / "r.json").read_text())["truth_comparison"]
    assert comparison["frames_expected"] == 2 ** 40 // 20
