"""walk.gif: an animation of the five-link figure from a run's truth trace (truth/).

Each frame draws the robot as it was (docs/report.md): the upper body (black), the outer leg
(green) and the inner leg (red) with thigh, shank and arc foot, the knee as a dot that is
filled while its latch holds and hollow while it is released, the floor, the valve state
(the four valve names, lit while energised) and the heel strikes (a star under the foot whose
switch just closed, for HEEL_MARK_S). The title, the valve names and the legend sit in bands
above and below the axes, at a size that reads (FIG_SIZE_IN at FIG_DPI), where the figure
cannot cross them. The camera follows the hip. The window is the last
`seconds` of the run (a fall, if there was one, is in it), played in real time at `fps`.
Written with matplotlib's Pillow writer (Pillow comes with matplotlib).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from maxloop.core.errors import UserError, os_error  # noqa: E402
from maxloop.sim.loop.plots import LEG_COLOURS, leg_points  # noqa: E402
from maxloop.sim.loop.trace import load_truth  # noqa: E402
from maxloop.sim.plant.params import MaxParams  # noqa: E402

DEFAULT_SECONDS = 6.0
DEFAULT_FPS = 15
FIG_SIZE_IN, FIG_DPI = (8.0, 6.4), 90       # 720 x 576 px: the legend and the valve names read
HEEL_MARK_S = 0.15
VALVES = ("FRONT", "BACK", "LATCH_OUTER", "LATCH_INNER")      # bits 0..3 (docs/architecture.md)
SWITCH_BITS = {"outer": 0, "inner": 1}                       # the inputs byte


def frame_rows(t_s: np.ndarray, seconds: float, fps: int) -> np.ndarray:
    """Row indices of the frames: the last `seconds` of the trace at `fps`."""
    t1 = float(t_s[-1])
    t0 = max(float(t_s[0]), t1 - seconds)
    times = np.arange(t0, t1 + 1e-9, 1.0 / fps)
    return np.clip(np.searchsorted(t_s, times), 0, len(t_s) - 1)


def heel_strike_rows(tr: Mapping[str, np.ndarray], leg: str) -> np.ndarray:
    """Rows where `leg`'s foot switch input closes (the firmware's heel strike)."""
    bit = (tr["inputs"].astype(int) >> SWITCH_BITS[leg]) & 1
    return np.flatnonzero(np.diff(bit) == 1) + 1


def write_walk_gif(path: Path, truth_path: Path, params: MaxParams,
                   seconds: float = DEFAULT_SECONDS, fps: int = DEFAULT_FPS) -> Path:
    """Write the animation; returns `path`."""
    if not (math.isfinite(seconds) and seconds > 0) or fps < 1:
        raise UserError(f"animation of {seconds:g} s at {fps} fps", "give a positive duration and fps")
    tr = load_truth(truth_path)
    if len(tr.get("t_s", ())) < 2:
        raise UserError(f"{truth_path} has no trace to animate", "give the truth/ of a sim run")
    t = tr["t_s"]
    rows = frame_rows(t, seconds, fps)
    strikes = {leg: t[heel_strike_rows(tr, leg)] for leg in SWITCH_BITS}
    # the floor: its height under the hip and under both feet, over the whole run
    fx = np.concatenate([tr["hip_x_m"], tr["outer_foot_x_m"], tr["inner_foot_x_m"]])
    fy = np.concatenate([tr["hip_y_m"] - tr["hip_height_m"],
                         tr["outer_foot_y_m"] - tr["outer_foot_height_m"],
                         tr["inner_foot_y_m"] - tr["inner_foot_height_m"]])
    order = np.argsort(fx)
    fx, fy = fx[order], fy[order]

    from maxloop.firmware.firmware import State

    fig = plt.figure(figsize=FIG_SIZE_IN, dpi=FIG_DPI)
    # the axes leave a band above for the title and the valves and one below for the legend,
    # so the walking figure never crosses them
    ax = fig.add_axes((0.04, 0.10, 0.92, 0.76))
    ax.set_aspect("equal")
    ax.set_ylim(-0.08, 1.2)
    ax.set_yticks([])
    floor_line, = ax.plot([], [], color="0.3", lw=1.2)
    body_line, = ax.plot([], [], color="k", lw=4, solid_capstyle="round")
    artists = {}
    for leg in ("outer", "inner"):
        colour = LEG_COLOURS[leg]
        artists[leg] = (ax.plot([], [], color=colour, lw=3)[0],          # thigh + shank
                        ax.plot([], [], color=colour, lw=2)[0],          # foot arc
                        ax.plot([], [], "o", ms=7, mec=colour, mew=2)[0],   # knee / latch
                        ax.plot([], [], "*", ms=14, color=colour)[0])    # heel strike
    hip_dot, = ax.plot([], [], "o", color="k", ms=5)
    title = fig.text(0.5, 0.955, "", fontsize=12, ha="center", va="center")
    valve_texts = [fig.text(0.06 + 0.235 * k, 0.895, name, fontsize=11, family="monospace", va="center",
                            bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.6"))
                   for k, name in enumerate(VALVES)]
    fig.text(0.5, 0.045, "green: outer leg   red: inner leg   knee dot filled: latched   "
             "star: heel strike   yellow: valve energised",
             fontsize=10, ha="center", va="center", color="0.25")

    def draw(i: int):
        hx, hy = tr["hip_x_m"][i], tr["hip_y_m"][i]
        ax.set_xlim(hx - 0.8, hx + 0.8)
        sel = (fx > hx - 1.0) & (fx < hx + 1.0)
        floor_line.set_data(fx[sel], fy[sel])
        psi = tr["body_angle_rad"][i]
        lb = params.body.length_m
        body_line.set_data([hx, hx + lb * math.sin(psi)], [hy, hy + lb * math.cos(psi)])
        hip_dot.set_data([hx], [hy])
        for leg, (limb, foot, knee, star) in artists.items():
            (kx, ky), (ex, ey), ax_, ay_ = leg_points(tr, i, leg, params)
            limb.set_data([hx, kx, ex], [hy, ky, ey])
            foot.set_data(ax_, ay_)
            knee.set_data([kx], [ky])
            knee.set_markerfacecolor(LEG_COLOURS[leg] if tr[f"{leg}_latched"][i] else "white")
            recent = strikes[leg][(strikes[leg] <= t[i]) & (strikes[leg] > t[i] - HEEL_MARK_S)]
            foot_x, foot_y = tr[f"{leg}_foot_x_m"][i], tr[f"{leg}_foot_y_m"][i]
            star.set_data(([foot_x], [foot_y - 0.03]) if len(recent) else ([], []))
        valves = int(tr["valves"][i])
        for k, text in enumerate(valve_texts):
            on = bool(valves >> k & 1)
            text.get_bbox_patch().set_facecolor("#ffd54f" if on else "white")
            text.set_color("k" if on else "0.6")
        try:
            state = State(int(tr["fw_state"][i])).name
        except ValueError:
            state = str(int(tr["fw_state"][i]))
        title.set_text(f"t = {t[i]:6.2f} s   x = {hx:5.2f} m   firmware {state}")
        return []

    anim = FuncAnimation(fig, draw, frames=list(rows), blit=False)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")     # never half a GIF under its name
    try:
        anim.save(str(tmp), writer=PillowWriter(fps=fps))
        os.replace(tmp, path)
    except OSError as err:
        raise os_error(err, f"cannot write {path}", "give a writable directory") from None
    finally:
        tmp.unlink(missing_ok=True)
        plt.close(fig)
    return path
