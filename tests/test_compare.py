"""maxloop compare: two runs side by side against the gait tolerances; two firmware revisions."""
from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from maxloop.host.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def a_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "a"
    assert main(["sim", "--seconds", "8", "--no-plots", "--out", str(out)]) == 0
    return out


def test_a_run_against_itself_is_within_every_tolerance(a_run, tmp_path, capsys):
    js = tmp_path / "c.json"
    assert main(["compare", str(a_run), str(a_run), "--json", str(js)]) == 0
    doc = json.loads(js.read_text())
    assert doc["passed"] and doc["outside_tolerance"] == []
    assert all(f["diff"] in (0.0, None) for f in doc["figures"])
    assert all(v["max_abs_shift_s"] in (0.0, None) and v["events_a"] == v["events_b"]
               for v in doc["valve_events"])
    assert doc["steps"]["paired"] == doc["steps"]["steps_a"] > 0
    assert "step length" in capsys.readouterr().out       # the table is on stdout


def test_a_figure_beyond_its_tolerance_exits_1(a_run, tmp_path):
    b = tmp_path / "b"
    shutil.copytree(a_run, b)
    summary = json.loads((b / "summary.json").read_text())
    summary["speed_m_s"] += 0.06                          # the tolerance is 0.05 m/s
    summary["step_length_m"] += 0.03                      # within its 0.035 m
    (b / "summary.json").write_text(json.dumps(summary))
    js = tmp_path / "c.json"
    assert main(["compare", str(a_run), str(b), "--json", str(js)]) == 1
    doc = json.loads(js.read_text())
    assert doc["outside_tolerance"] == ["speed_m_s"]
    speed = next(f for f in doc["figures"] if f["key"] == "speed_m_s")
    assert speed["diff"] == pytest.approx(0.06) and speed["tolerance"] == 0.05


def test_bad_arguments_are_user_errors(a_run, tmp_path, capsys):
    assert main(["compare", str(a_run)]) == 2
    assert main(["compare", str(a_run), str(tmp_path)]) == 2          # not a run directory
    assert "not a run directory" in capsys.readouterr().err
    assert main(["compare", "--firmware-rev", "no-such-rev-xyz", "--firmware-rev", "HEAD",
                 "--out", str(tmp_path / "o")]) == 2


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t",
                           *args], capture_output=True, text=True, check=True).stdout.strip()


@pytest.fixture(scope="module")
def two_revisions(tmp_path_factory):
    """A repository with two commits whose firmware differs in one parameter: the knee-latch
    pulse, 60 ms (the default) then 8 ms (too short to release the latch: the knee stays
    straight and the swing foot scuffs)."""
    repo = tmp_path_factory.mktemp("repo")
    shutil.copy(ROOT / "Makefile", repo / "Makefile")
    shutil.copytree(ROOT / "firmware", repo / "firmware")
    _git(repo, "init", "-q")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-qm", "default firmware")
    # the parameter's one line in the firmware's parameter list (firmware/src/params_list.h)
    params_list = repo / "firmware" / "src" / "params_list.h"
    text = params_list.read_text()
    line = next(ln for ln in text.splitlines() if "X(latch_pulse_ms," in ln)
    assert " 60u," in line
    params_list.write_text(text.replace(line, line.replace(" 60u,", " 8u, ", 1)))
    _git(repo, "commit", "-qam", "latch pulse 8 ms")
    return repo


def test_two_revisions_that_differ_in_one_parameter(two_revisions, tmp_path, monkeypatch):
    monkeypatch.setenv("MAXLOOP_CACHE", str(tmp_path / "cache"))
    js = tmp_path / "c.json"
    code = main(["compare", "--firmware-rev", "HEAD~1", "--firmware-rev", "HEAD",
                 "--repo", str(two_revisions), "--seconds", "8", "--out", str(tmp_path / "o"),
                 "--json", str(js)])
    doc = json.loads(js.read_text())
    assert doc["settings_differ"]["firmware_params.latch_pulse_ms"] == {"a": 60, "b": 8}
    assert doc["settings_differ"]["firmware.rev"] == {"a": "HEAD~1", "b": "HEAD"}
    fell = next(f for f in doc["figures"] if f["key"] == "fell")
    assert fell["a"] is False and fell["b"] is True and fell["within"] is False
    assert code == 1 and "fell" in doc["outside_tolerance"]
    # each revision was built once, in a directory named by its tree hash
    trees = {_git(two_revisions, "rev-parse", f"{r}^{{tree}}") for r in ("HEAD", "HEAD~1")}
    assert {p.name for p in (tmp_path / "cache" / "fw-rev").iterdir()} == trees


def test_the_same_revision_twice_is_within_the_tolerance(two_revisions, tmp_path, monkeypatch):
    monkeypatch.setenv("MAXLOOP_CACHE", str(tmp_path / "cache"))
    js = tmp_path / "c.json"
    assert main(["compare", "--firmware-rev", "HEAD~1", "--firmware-rev", "HEAD~1",
                 "--repo", str(two_revisions), "--seconds", "8", "--out", str(tmp_path / "o"),
                 "--json", str(js)]) == 0
    doc = json.loads(js.read_text())
    assert doc["passed"] and "firmware_params.latch_pulse_ms" not in doc["settings_differ"]
    assert len(list((tmp_path / "cache" / "fw-rev").iterdir())) == 1


def test_a_broken_cached_build_is_rebuilt(two_revisions, tmp_path, monkeypatch):
    from maxloop.host.fwrev import build_revision
    from maxloop.host.provenance import sha256_file

    cache = tmp_path / "cache"
    first = build_revision("HEAD", two_revisions, cache)
    digest = sha256_file(first.library)
    first.library.unlink()                       # a cache someone cleaned by hand
    again = build_revision("HEAD", two_revisions, cache)
    assert again.library == first.library and sha256_file(again.library) == digest
    assert again.origin["tree"] == _git(two_revisions, "rev-parse", "HEAD^{tree}")
