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


def _dom(tmp_path: Path, page: Path) -> str:
    dom = _browser(tmp_path, "--virtual-time-budget=10000", "--dump-dom", page.as_uri())
    assert dom.returncode == 0, dom.stderr[-2000:]
    return dom.stdout


def test_the_page_shows_calibration_tolerance_verdicts_and_the_timeline(run_dir, tmp_path):
    """The sections the terminal shows: the calibration note, ok / MISS beside each figure with
    a tolerance, and the valve, switch and firmware-state timeline of the last seconds."""
    from maxloop.host.report_html import TIMELINE_S
    from maxloop.sim.loop.trace import load_truth
    from maxloop.sim.plant.params import calibrated_figures, load_params

    dom = _dom(tmp_path, run_dir / "report.html")
    calibration = re.search(r'<div id="calibration">(.*?)</div>', dom, re.S).group(1)
    for name in calibrated_figures(load_params(None)):
        assert name in calibration
    verdicts = re.findall(r'<span class="(ok|bad)">(ok|MISS)</span>', dom)
    assert len(verdicts) >= 5 and all((c == "ok") == (w == "ok") for c, w in verdicts)
    assert "of the study's" in dom           # a figure with a reference but no tolerance: how far
    svg = re.search(r'<svg id="timeline".*?</svg>', dom, re.S).group(0)
    # every valve switching in the last seconds of the trace is a bar edge on the timeline
    truth = load_truth(run_dir / "truth.npz")
    sel = truth["t_s"] >= truth["t_s"][-1] - TIMELINE_S
    front = (truth["valves"][sel].astype(int) & 1)
    rises = int((np.diff(np.concatenate(([0], front))) == 1).sum())
    assert svg.count('data-row="FRONT"') == rises > 0
    assert 'data-row="outer switch"' in svg and 'class="state"' in svg


def test_the_page_shows_the_injected_fault_table(tmp_path):
    from maxloop.host.report_html import write_report
    from maxloop.sim.plant.params import load_params

    out = tmp_path / "f"
    assert main(["sim", "--seconds", "6", "--no-plots", "--allow-fall", "--quiet", "--out", str(out),
                 "--inject", "switch-stuck-open:foot=outer,at=3"]) == 0
    page = write_report(out, load_params(None))
    dom = _dom(tmp_path, page)
    table = re.search(r'<table id="fault-table">(.*?)</table>', dom, re.S).group(1)
    fault = json.loads((out / "summary.json").read_text())["faults"][0]
    assert "switch-stuck-open" in table and fault["fault_code"] in table
    assert f"{fault['time_to_detect_s']:.3f} s" in table and "all off (safe)" in table


def test_walk_gif_is_large_enough_for_its_legend(run_dir):
    from maxloop.host.animate import FIG_DPI, FIG_SIZE_IN
    with Image.open(run_dir / "walk.gif") as gif:
        assert gif.size == (round(FIG_SIZE_IN[0] * FIG_DPI), round(FIG_SIZE_IN[1] * FIG_DPI))
        assert gif.size[0] >= 700
        gif.seek(gif.n_frames // 2)
        frame = np.asarray(gif.convert("RGB"), dtype=int)
    # the legend's band below the axes holds text (dark pixels) and no leg colour: the walking
    # figure never reaches it
    band = frame[int(0.92 * frame.shape[0]):]
    assert (band.sum(axis=2) < 300).sum() > 100
    green, red = np.array([44, 160, 44]), np.array([214, 39, 40])
    for colour in (green, red):
        assert (np.abs(band.reshape(-1, 3) - colour).sum(axis=1) < 30).sum() == 0
