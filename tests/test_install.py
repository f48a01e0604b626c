"""`pip install <checkout>` (not editable) gives a package that works anywhere: the wheel built
from this checkout, installed into a new virtual environment, runs from another folder.

The wheel is built as pip builds it (meson-python; without build isolation, with this venv's
meson-python, so that the test needs no package index), installed into a new venv with
`--no-deps`; the dependencies are this venv's, seen through a folder of links to them that
leaves out this venv's editable maxloop.
"""
from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from test_api import USER_TEST

ROOT = Path(__file__).resolve().parents[1]
EDITABLE = ("maxloop", "_maxloop_editable_loader", "__editable__")

pytestmark = pytest.mark.slow


def run(cmd: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "MAXLOOP_FW", "VIRTUAL_ENV"))}
    # meson-python finds meson and ninja beside this venv's python
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 or not check, f"{cmd}:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("install")
    wheels = tmp / "wheels"
    run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "-w", str(wheels), str(ROOT)], cwd=tmp)
    (wheel,) = wheels.glob("maxloop-*.whl")
    env = tmp / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", str(env)], cwd=tmp)
    site = Path(sysconfig.get_path("purelib", vars={"base": str(env), "platbase": str(env)}))
    deps = tmp / "deps"
    deps.mkdir()
    ours = Path(sysconfig.get_path("purelib"))
    for entry in ours.iterdir():
        if not entry.name.startswith(EDITABLE) and not entry.name.endswith(".pth"):
            (deps / entry.name).symlink_to(entry)
    (site / "deps.pth").write_text(f"{deps}\n")
    run([sys.executable, "-m", "pip", "--python", str(env / "bin" / "python"), "install", "-q",
         "--no-deps", "--no-index", str(wheel)], cwd=tmp)
    return env


def test_the_installed_package_runs_from_another_folder(venv, tmp_path):
    py, cli = str(venv / "bin" / "python"), str(venv / "bin" / "maxloop")
    where = run([py, "-c", "import maxloop, maxloop.firmware.firmware as f; print(maxloop.__file__); "
                 "print(f.LIBRARY_PATH)"], cwd=tmp_path).stdout.split()
    assert all(Path(p).is_relative_to(venv) for p in where), where      # not the checkout's
    site = Path(where[0]).parents[1]
    assert not {"core", "binding", "host", "sim"} & {p.name for p in site.iterdir()}
    assert run([cli, "--version"], cwd=tmp_path).stdout.startswith("maxloop 0.1.0")
    sim = run([cli, "sim", "--seconds", "10", "--no-plots", "--out", "run"], cwd=tmp_path)
    assert "gate: passed" in sim.stdout + sim.stderr and (tmp_path / "run" / "summary.json").is_file()
    speed = float(run([py, "-c", "import maxloop; print(maxloop.walk(seconds=10).summary['speed_m_s'])"],
                      cwd=tmp_path).stdout)
    assert 0.3 < speed < 0.55          # the reference gait's 0.42 m/s, as the checkout walks it


def test_a_users_test_with_the_walk_fixture_runs_on_the_installed_package(venv, tmp_path):
    (tmp_path / "test_user.py").write_text(USER_TEST)
    out = run([str(venv / "bin" / "python"), "-m", "pytest", "-q", "-p", "no:cacheprovider",
               "-p", "no:xdist", "test_user.py"], cwd=tmp_path, check=False)
    assert "1 failed, 1 passed" in out.stdout, out.stdout[-3000:]
    assert "test_a_30_mm_ledge" in out.stdout and "the walk fell (" in out.stdout
