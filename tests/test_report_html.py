"""walk.gif and report.html: the animation moves, the page loads in a real browser and shows
its images."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from maxloop.host.cli import main

BROWSER = "chromium-headless-shell"
BROWSER_FLAGS = ("--no-sandbox", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--disable-gpu")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("show") / "r"
    assert main(["sim", "--seconds", "8", "--out", str(out)]) == 0
    return out


def _browser(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    exe = shutil.which(BROWSER)
    if exe is None:
        pytest.fail(f"{BROWSER} is not installed: run tools/setup_browser.sh (make test does)")
    return subprocess.run([exe, *BROWSER_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args],
                          capture_output=True, text=True, timeout=120)


def test_walk_gif_animates_the_last_seconds(run_dir):
    from maxloop.host.animate import DEFAULT_FPS, DEFAULT_SECONDS
    with Image.open(run_dir / "walk.gif") as gif:
        assert gif.n_frames == int(DEFAULT_SECONDS * DEFAULT_FPS) + 1
        frames = []
        for k in (0, gif.n_frames // 2):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("RGB"), dtype=int))
    assert np.abs(frames[0] - frames[1]).sum() > 0          # the figure moves
    # both legs are drawn in their colours (matplotlib C2 green, C3 red) in a frame
    pixels = frames[1].reshape(-1, 3)
    green, red = np.array([44, 160, 44]), np.array([214, 39, 40])
    assert (np.abs(pixels - green).sum(axis=1) < 30).sum() > 50
    assert (np.abs(pixels - red).sum(axis=1) < 30).sum() > 50


def test_the_report_page_loads_and_shows_its_images(run_dir, tmp_path):
    page = run_dir / "report.html"
    text = page.read_text()
    assert "src='data:image/gif;base64," in text
    assert not re.search(r"(src|href)=['\"](?!data:)", text)       # self-contained: nothing fetched
    dom = _browser(tmp_path, "--virtual-time-budget=10000", "--dump-dom", page.as_uri())
    assert dom.returncode == 0, dom.stderr[-2000:]
    body = re.search(r"<body([^>]*)>", dom.stdout).group(1)
    attrs = dict(re.findall(r'([\w-]+)="([^"]*)"', body))
    assert attrs["data-ready"] == "1"
    assert attrs["data-errors"] == ""
    assert attrs["data-images-total"] == "3"                        # walk.gif, traces, stick
    assert attrs["data-images-loaded"] == "3"
    summary = json.loads((run_dir / "summary.json").read_text())
    assert f"{summary['speed_m_s']:.3f}" in dom.stdout              # the figures are on it
    assert json.loads((run_dir / "run.json").read_text())["provenance"]["git"]["commit"] in dom.stdout
    shot = tmp_path / "page.png"
    _browser(tmp_path, f"--screenshot={shot}", "--window-size=1200,1600", page.as_uri())
    with Image.open(shot) as im:
        assert im.size == (1200, 1600)
        colours = np.unique(np.asarray(im.convert("RGB")).reshape(-1, 3), axis=0)
        assert len(colours) > 100                                    # not a blank page


def test_a_broken_image_is_seen_by_the_check(run_dir, tmp_path):
    """The browser check can fail: a page whose image does not decode reports fewer loaded."""
    broken = tmp_path / "broken.html"
    broken.write_text((run_dir / "report.html").read_text().replace(
        "data:image/gif;base64,", "data:image/gif;base64,AAAA", 1))
    dom = _browser(tmp_path, "--virtual-time-budget=10000", "--dump-dom", broken.as_uri())
    attrs = dict(re.findall(r'([\w-]+)="([^"]*)"', re.search(r"<body([^>]*)>", dom.stdout).group(1)))
    assert attrs["data-images-total"] == "3" and attrs["data-images-loaded"] == "2"


def test_replay_animate_writes_the_gif(run_dir, tmp_path):
    assert main(["replay", str(run_dir), "--out", str(tmp_path), "--animate"]) == 0
    with Image.open(tmp_path / "walk.gif") as gif:
        assert gif.n_frames > 10
