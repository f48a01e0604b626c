"""PNG plots of a run: time traces like the study's figures, and a stick-figure strip of a step."""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sim.cosim import RunResult  # noqa: E402
from sim.params import MaxParams  # noqa: E402

if TYPE_CHECKING:
    from sim.sweep import SweepResult


def _save(fig: "plt.Figure", path: Path) -> Path:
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
    ax.plot(t, tr["outer_knee_rad"][i0:i1], label="outer knee")
    ax.plot(t, tr["inner_knee_rad"][i0:i1], label="inner knee")
    ax.set_ylabel("knee flexion [rad]")
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[3]
    ax.plot(t, 1e3 * tr["outer_foot_height_m"][i0:i1], label="outer foot")
    ax.plot(t, 1e3 * tr["inner_foot_height_m"][i0:i1], label="inner foot")
    ax.axhline(1e3 * params.gait.nominal_clearance_m, color="0.6", ls=":")
    ax.set_ylim(-2, 60)
    ax.set_ylabel("foot height [mm]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper right", fontsize=8)
    for h in result.gait.heel_strikes:
        if t[0] <= h.t_s <= t[-1]:
            for a in axes:
                a.axvline(h.t_s, color="C3" if h.foot == "inner" else "C2", lw=0.6, alpha=0.6)
    fig.suptitle("Max in closed loop (dotted: the study's figures; lines: heel strikes, "
                 "green outer, red inner)", fontsize=10)
    return _save(fig, path)


def plot_stick_strip(path: Path, result: RunResult, params: MaxParams, frames: int = 10) -> Path:
    """Stick figures of the robot at `frames` instants through one steady step."""
    tr = result.truth
    i0, i1 = _window(result, 1)
    rows = np.linspace(i0, i1 - 1, frames).astype(int)
    lt, ls, lb = params.thigh.length_m, params.shank.length_m, params.body.length_m
    r, off = params.foot.radius_m, params.foot.forward_offset_m
    half = params.foot_arc.half_angle_rad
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
        for leg, colour in (("outer", "C2"), ("inner", "C3")):
            th = tr[f"{leg}_leg_angle_rad"][i]
            sh = th + tr[f"{leg}_knee_rad"][i]             # shank, forward positive
            kx, ky = hx - lt * math.sin(th), hy - lt * math.cos(th)
            ax.plot([hx + dx, kx + dx], [hy, ky], color=colour, lw=2)
            # foot circle centre in the shank frame (forward offset, down shank - radius)
            down = ls - r
            cx = kx - down * math.sin(sh) + off * math.cos(sh)
            cy = ky - down * math.cos(sh) - off * math.sin(sh)
            ax.plot([kx + dx, cx + dx - r * math.sin(sh)], [ky, cy - r * math.cos(sh)],
                    color=colour, lw=2)
            arc = np.linspace(-half, half, 20)
            ax.plot(cx + dx - r * np.sin(sh + arc), cy - r * np.cos(sh + arc), color=colour, lw=1.5)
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
    return _save(fig, path)


# The panels of a sweep plot: (summary key, label with unit).
SWEEP_PANELS = (("speed_m_s", "speed [m/s]"), ("step_frequency_hz", "step frequency [Hz]"),
                ("step_length_m", "step length [m]"),
                ("interleg_at_heelstrike_rad", "interleg at heel strike [rad]"))
SWEEP_MAX_LINES = 8


def plot_sweep(path: Path, result: "SweepResult", params: MaxParams) -> Path:
    """Gait figures against the first swept parameter, one line per value of the others.

    Shaded: the reference value and the issue's tolerance. Crosses: walks that fell (red) or
    stopped (orange), at their steady-gait figures when they had any."""
    from sim.report import reference_of

    first, rest = result.axes[0], result.axes[1:]
    lines: dict[tuple, list[dict]] = {}
    for row in result.rows:
        lines.setdefault(tuple(row[a.name] for a in rest), []).append(row)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for ax, (key, label) in zip(axes.flat, SWEEP_PANELS):
        if (band := reference_of(params, key)) is not None:
            ref, tol = band
            ax.axhspan(ref - tol, ref + tol, color="0.9")
            ax.axhline(ref, color="0.6", ls=":")
        for n, (others, rows) in enumerate(list(lines.items())[:SWEEP_MAX_LINES]):
            name = ", ".join(f"{a.name}={v:g}" for a, v in zip(rest, others)) or None
            x = [r[first.name] for r in rows]
            y = [np.nan if r[key] is None else r[key] for r in rows]
            ax.plot(x, y, "o-", color=f"C{n}", ms=4, label=name)
            for ended, colour in (("fell", "C3"), ("stopped_time_s", "C1")):
                marks = [(xi, yi) for xi, yi, r in zip(x, y, rows)
                         if r[ended] and (ended == "fell" or not r["fell"])]
                if marks:
                    fx, fy = zip(*marks)
                    fy = [ax.get_ylim()[0] if math.isnan(v) else v for v in fy]
                    ax.plot(fx, fy, "x", color=colour, ms=9, mew=2)
        ax.set_ylabel(label)
    for ax in axes[1]:
        ax.set_xlabel(first.name)
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(6))
    if rest:
        axes[0][0].legend(fontsize=7, loc="best")
    more = len(lines) - SWEEP_MAX_LINES
    s = result.settings
    fig.suptitle(f"sweep of {first.name}: {s['seconds']:g} s walks, seed {s['seed']}, "
                 f"{s['launch']} launch, floor: {s['floor']}\n"
                 f"grey: reference and tolerance; x: fell (red), stopped (orange)"
                 + (f"; {more} more lines not drawn" if more > 0 else ""), fontsize=9)
    return _save(fig, path)


def plot_stability(path: Path, walks: list, results: list) -> Path:
    """Deviation of the end state from the fixed point, stride by stride, for every launch
    (log scale, in units of the reference tolerances), beside the decay the largest estimated
    multiplier predicts; one panel per section (sim/stability.py)."""
    from sim.stability import END_STATE_SCALE, NOISE_FLOOR_FACTOR, SKIP_STRIDES, stride_states

    fig, axes = plt.subplots(1, len(results), figsize=(11, 4.2), sharey=True)
    for ax, m in zip(np.atleast_1d(axes), results):
        starts = []
        for w in walks:
            x = stride_states(w, m.section)
            if len(x) == 0:
                continue
            e = np.linalg.norm((x - m.fixed_point) / END_STATE_SCALE, axis=1)
            ax.semilogy(np.arange(len(e)), e, color="C3" if w.fell else "C0", lw=0.8, alpha=0.7)
            if not w.fell and len(e) > SKIP_STRIDES:
                starts.append(e[SKIP_STRIDES])
        ax.axhline(NOISE_FLOOR_FACTOR * m.noise, color="0.5", ls=":", lw=1)
        if starts:
            k = np.arange(SKIP_STRIDES, SKIP_STRIDES + 7)
            ax.semilogy(k, np.median(starts) * m.largest ** (k - SKIP_STRIDES), "k--", lw=1.5,
                        label=f"largest multiplier {m.largest:.2f}")
            ax.legend(fontsize=8, loc="upper right")
        ax.set_title(f"heel strikes of the {m.section} foot", fontsize=10)
        ax.set_xlabel("stride")
    np.atleast_1d(axes)[0].set_ylabel("|end-state deviation| (reference tolerances)")
    fig.suptitle("recovery from perturbed launches (blue: walked on, red: fell; dotted: fit's "
                 "noise floor)", fontsize=10)
    return _save(fig, path)
