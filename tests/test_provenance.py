"""Provenance: run.json and the studies' JSON say which code, firmware, Python and parameter
file made them, run directories never collide, the packages are pinned, SDCC is checked."""
from __future__ import annotations

import hashlib
import importlib.metadata
import json
import platform
import re
import subprocess
import sys
from pathlib import Path

import pytest

from maxloop.firmware.firmware import LIBRARY_PATH
from maxloop.host.cli import main

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "sim" / "config" / "max.toml"
LIB = LIBRARY_PATH      # the package's own library, the default firmware


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                          check=True).stdout.strip()


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("prov") / "r"
    argv = ["sim", "--steps", "2", "--seed", "3", "--no-plots", "--out", str(out)]
    assert main(argv) == 0
    return out, argv


def test_run_json_records_where_the_run_came_from(run_dir):
    out, argv = run_dir
    prov = json.loads((out / "run.json").read_text())["provenance"]
    assert prov["git"]["commit"] == _git("rev-parse", "HEAD")
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    assert prov["git"]["dirty"] is dirty
    assert prov["maxloop_version"] == importlib.metadata.version("maxloop")
    assert prov["firmware"]["library"] == str(LIB)
    assert prov["firmware"]["library_sha256"] == _sha(LIB)
    assert prov["firmware"]["origin"] == "build"
    assert prov["python"]["version"] == platform.python_version()
    assert prov["python"]["executable"] == sys.executable
    import numpy
    import pymunk
    assert prov["packages"]["numpy"] == numpy.__version__
    assert prov["packages"]["pymunk"] == pymunk.version
    assert prov["command_line"] == ["maxloop", *argv]
    assert prov["params"]["path"] == str(PARAMS) and prov["params"]["sha256"] == _sha(PARAMS)
    # the parameter file itself, byte for byte, beside the run
    assert (out / prov["params"]["copy"]).read_bytes() == PARAMS.read_bytes()


def test_a_study_records_it_too(tmp_path):
    out = tmp_path / "sw"
    assert main(["sweep", "--set", "firmware.debounce_ms=5", "--seconds", "5", "--jobs", "1",
                 "--no-plots", "--out", str(out)]) == 0
    prov = json.loads((out / "sweep.json").read_text())["provenance"]
    assert prov["git"]["commit"] == _git("rev-parse", "HEAD")
    assert prov["firmware"]["library_sha256"] == _sha(LIB)
    assert (out / "params.toml").read_bytes() == PARAMS.read_bytes()


def test_firmware_lib_runs_another_library_and_says_so(tmp_path):
    other = tmp_path / "copy.so"
    other.write_bytes(LIB.read_bytes())
    out = tmp_path / "r"
    assert main(["sim", "--steps", "1", "--no-plots", "--out", str(out), "--firmware-lib", str(other)]) == 0
    fw = json.loads((out / "run.json").read_text())["provenance"]["firmware"]
    assert fw["library"] == str(other) and fw["origin"] == "--firmware-lib"
    assert main(["sim", "--steps", "1", "--firmware-lib", str(tmp_path / "none.so")]) == 2


def test_two_runs_in_the_same_second_get_two_directories(tmp_path, monkeypatch):
    import time
    from maxloop.host.outdir import new_run_dir
    monkeypatch.setattr(time, "strftime", lambda fmt, *a: "20260101-000000")
    dirs = [new_run_dir(tmp_path) for _ in range(3)]
    assert [d.name for d in dirs] == ["20260101-000000", "20260101-000000-2", "20260101-000000-3"]
    assert all(d.is_dir() for d in dirs)


def test_maxloop_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert f"maxloop {importlib.metadata.version('maxloop')}" in out
    assert _git("rev-parse", "HEAD")[:12] in out


def test_the_constraints_pin_every_installed_package():
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, _, version = line.partition("==")
            pins[name.lower().replace("_", "-")] = version
    installed = {d.metadata["Name"].lower().replace("_", "-"): d.version
                 for d in importlib.metadata.distributions() if d.metadata["Name"]}
    installed.pop("maxloop", None)
    for name in ("pip", "setuptools", "wheel"):        # the venv's own tools
        installed.pop(name, None)
    assert pins == installed
    assert "-c constraints.txt" in (ROOT / "tools" / "bootstrap_venv.sh").read_text()


def test_the_sdcc_version_is_named_and_checked():
    expected = (ROOT / "tools" / "pic" / "sdcc.version").read_text().strip()
    assert re.fullmatch(r"\d+\.\d+\.\d+", expected)
    assert "tools/pic/sdcc.version" in (ROOT / "tools" / "pic" / "build_firmware.sh").read_text()


@pytest.mark.pic
def test_the_toolchain_is_the_named_sdcc():
    expected = (ROOT / "tools" / "pic" / "sdcc.version").read_text().strip()
    prefix = subprocess.run([str(ROOT / "tools" / "pic" / "setup_toolchain.sh")], capture_output=True,
                            text=True, check=True).stdout.strip().splitlines()[-1]
    out = subprocess.run([f"{prefix}/bin/sdcc", "--version"], capture_output=True, text=True).stdout
    assert f" {expected} " in out


def test_sweep_and_stability_run_another_library_and_say_so(tmp_path):
    other = tmp_path / "copy.so"
    other.write_bytes(LIB.read_bytes())
    assert main(["sweep", "--set", "firmware.debounce_ms=5", "--seconds", "5", "--jobs", "1",
                 "--no-plots", "--out", str(tmp_path / "sw"), "--firmware-lib", str(other)]) == 0
    fw = json.loads((tmp_path / "sw" / "sweep.json").read_text())["provenance"]["firmware"]
    assert fw["library"] == str(other) and fw["library_sha256"] == _sha(LIB)
    # stability: every launch falls here (spread 8), which is its gate's concern, not this test's
    main(["stability", "--launches", "2", "--seconds", "15", "--spread", "8", "--jobs", "1",
          "--no-plots", "--out", str(tmp_path / "st"), "--firmware-lib", str(other)])
    doc = json.loads((tmp_path / "st" / "stability.json").read_text())
    assert doc["provenance"]["firmware"]["library"] == str(other)
    assert doc["provenance"]["command_line"][:2] == ["maxloop", "stability"]


@pytest.mark.pic
def test_the_pic_report_names_its_image_and_hash(capsys):
    image = ROOT / "build" / "pic16f877" / "maxloop.hex"
    assert main(["pic", "report", "--json", "-"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["image"] == str(image) and rep["image_sha256"] == _sha(image)
