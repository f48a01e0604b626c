"""Studies on the chip: `maxloop basin` and `maxloop survival` with --target both walk their
starts on the host library and again on the PIC image in gpsim (one processor per worker
process) and the outcomes agree start for start (docs/pic.md "Studies on the chip")."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.pic
ROOT = Path(__file__).resolve().parents[1]
MAXLOOP = str(Path(sys.executable).with_name("maxloop"))


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([MAXLOOP, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=900, stdin=subprocess.DEVNULL)


def test_a_basin_section_on_the_pic_gives_the_host_builds_outcomes(tmp_path):
    if not (ROOT / "build" / "pic16f877" / "maxloop.cod").is_file():
        pytest.skip("needs the PIC image (make firmware pil)")
    out = tmp_path / "basin"
    proc = _run("basin", "--grid", "3", "--coarse", "3", "--strides", "2", "--target", "both",
                "--jobs", "2", "--no-plots", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    agreement = json.loads((out / "pic_agreement.json").read_text())
    assert agreement["starts"] == 9 and agreement["equal"] == 9, agreement
    # more than one outcome on the section: the agreement is not that of a uniform map
    assert len({o["pic"] for o in agreement["outcomes"].values()}) > 1
    assert "9 of 9 starts walked to the host build's outcome" in proc.stdout


def test_survival_on_the_pic_gives_the_host_builds_outcomes(tmp_path):
    if not (ROOT / "build" / "pic16f877" / "maxloop.cod").is_file():
        pytest.skip("needs the PIC image (make firmware pil)")
    out = tmp_path / "survival"
    proc = _run("survival", "--disturbance", "push", "--sizes", "push=0,3", "--phases", "1",
                "--seeds", "1", "--steps-after", "3", "--target", "both", "--jobs", "2", "--no-plots",
                "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    agreement = json.loads((out / "pic_agreement.json").read_text())
    assert agreement["walks"] == 2 and agreement["equal"] == 2, agreement
    assert agreement["pic_cpu_s"] > agreement["host_cpu_s"]      # the walks really ran in gpsim
