"""PNG plots of a run: time traces like the study's figures, and a stick-figure strip of a step."""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from maxloop.sim.loop.cosim import RunResult  # noqa: E402
from maxloop.sim.plant.params import MaxParams  # noqa: E402

# One colour per leg in every plot and the animation: outer green, inner red.
LEG_COLOURS = {"outer": "C2", "inner": "C3"}


def save_figure(fig: "plt.Figure", path: Path) -> Path:
    """Lay out, write the PNG, free the figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _window(result: RunResult, n_steps: int) -> tuple[int, int]:
    """Rows of `n_steps` steady steps (or whatever the run has)."""
    t = result.truth["t_s"]
    steady = result.gait.steady
    if not steady:
        return 0, len(t)
    first = steady[0]
    last = steady[min(n_steps, len(steady)) - 1]
    i0 = int(np.searchsorted(t, first.start_s))
    i1 = int(np.searchsorted(t, last.start_s + last.duration_s))
    return i0, max(i1, i0 + 2)


def plot_traces(path: Path, result: RunResult, params: MaxParams, n_steps: int = 4) -> Path:
    """Body angle, interleg angle, knee angles and foot clearance over a few steady steps."""
    tr = result.truth
    i0, i1 = _window(result, n_steps)
    t = tr["t_s"][i0:i1]
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    ax = axes[0]
    ax.plot(t, tr["body_angle_rad"][i0:i1], color="k")
    ax.axhline(params.gait.body_pitch_max_rad, color="0.6", ls=":")
    ax.axhline(-params.gait.body_pitch_max_rad, color="0.6", ls=":")
    ax.set_ylabel("body pitch [rad]\n(forward +)")
    ax = axes[1]
    ax.plot(t, tr["interleg_rad"][i0:i1], color="C0")
    for s in (1, -1):
        ax.axhline(s * params.gait.interleg_at_heelstrike_rad, color="0.6", ls=":")
    ax.set_ylabel("interleg [rad]\n(inner - outer)")
    ax = axes[2]
    for leg in ("outer", "inner"):
        ax.plot(t, tr[f"{leg}_knee_rad"][i0:i1], color=LEG_COLOURS[leg], label=f"{leg} knee")
    ax.set_ylabel("knee flexion [rad]")
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[3]
    for leg in ("outer", "inner"):
        ax.plot(t, 1e3 * tr[f"{leg}_foot_height_m"][i0:i1], color=LEG_COLOURS[leg],
                label=f"{leg} foot")
    ax.axhline(1e3 * params.gait.nominal_clearance_m, color="0.6", ls=":")
    ax.set_ylim(-2, 60)
    ax.set_ylabel("foot height [mm]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper right", fontsize=8)
    for h in result.gait.heel_strikes:
        if t[0] <= h.t_s <= t[-1]:
            for a in axes:
                a.axvline(h.t_s, color=LEG_COLOURS[h.foot], lw=0.6, alpha=0.6)
    fig.suptitle("Max in closed loop (dotted: the study's figures; lines: heel strikes, "
                 "green outer, red inner)", fontsize=10)
    return save_figure(fig, path)


def leg_points(tr, i: int, leg: str, params: MaxParams):
    """(knee (x, y), shank end (x, y), foot arc xs, ys) of `leg` ("outer"/"inner") in truth
    row i: the thigh from its angle (clockwise from hanging), the shank from the knee flexion,
    the arc foot about its centre (docs/plant.md). Used by the stick strip and walk.gif."""
    lt, ls = params.thigh.length_m, params.shank.length_m
    r, off = params.foot.radius_m, params.foot.forward_offset_m
    half = params.foot_arc.half_angle_rad
    hx, hy = tr["hip_x_m"][i], tr["hip_y_m"][i]
    th = tr[f"{leg}_leg_angle_rad"][i]
    sh = th + tr[f"{leg}_knee_rad"][i]             # shank, forward positive
    kx, ky = hx - lt * math.sin(th), hy - lt * math.cos(th)
    # foot circle centre in the shank frame (forward offset, down shank - radius)
    down = ls - r
    cx = kx - down * math.sin(sh) + off * math.cos(sh)
    cy = ky - down * math.cos(sh) - off * math.sin(sh)
    arc = np.linspace(-half, half, 20)
    return ((kx, ky), (cx - r * math.sin(sh), cy - r * math.cos(sh)),
            cx - r * np.sin(sh + arc), cy - r * np.cos(sh + arc))


def plot_stick_strip(path: Path, result: RunResult, params: MaxParams, frames: int = 10) -> Path:
    """Stick figures of the robot at `frames` instants through one steady step."""
    tr = result.truth
    i0, i1 = _window(result, 1)
    rows = np.linspace(i0, i1 - 1, frames).astype(int)
    lb = params.body.length_m
    fig, ax = plt.subplots(figsize=(12, 3.6))
    x_shift = 0.0
    spacing = 0.45
    for n, i in enumerate(rows):
        hx, hy = tr["hip_x_m"][i], tr["hip_y_m"][i]
        dx = n * spacing - (hx - tr["hip_x_m"][rows[0]])   # spread the figures out
        shade = 0.15 + 0.6 * (1 - n / max(1, frames - 1))
        psi = tr["body_angle_rad"][i]
        ax.plot([hx + dx, hx + dx + lb * math.sin(psi)], [hy, hy + lb * math.cos(psi)],
                color=(shade, shade, shade), lw=3)
        for leg, colour in LEG_COLOURS.items():
            (kx, ky), (ex, ey), arc_x, arc_y = leg_points(tr, i, leg, params)
            ax.plot([hx + dx, kx + dx, ex + dx], [hy, ky, ey], color=colour, lw=2)
            ax.plot(arc_x + dx, arc_y, color=colour, lw=1.5)
        x_shift = hx + dx
    x0 = tr["hip_x_m"][rows[0]]
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(x0 - 0.5, x_shift + 0.5)
    ax.set_ylim(-0.05, 1.15)
    t0, t1 = tr["t_s"][rows[0]], tr["t_s"][rows[-1]]
    ax.set_title(f"one step, t = {t0:.2f} .. {t1:.2f} s (figures spread {spacing} m apart; "
                 "green outer leg, red inner leg)", fontsize=10)
    ax.set_xticks([])
    return save_figure(fig, path)
