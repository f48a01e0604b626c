"""PNG plots of the studies: gait figures across a sweep, recovery from perturbed launches."""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib.ticker
import numpy as np

from maxloop.sim.loop.plots import plt, save_figure
from maxloop.sim.loop.report import reference_of
from maxloop.sim.plant.params import MaxParams
from maxloop.sim.studies.stability import END_STATE_SCALE, NOISE_FLOOR_FACTOR, SKIP_STRIDES, stride_states
from maxloop.sim.studies.sweep import SweepResult


# The panels of a sweep plot: (summary key, label with unit).
SWEEP_PANELS = (("speed_m_s", "speed [m/s]"), ("step_frequency_hz", "step frequency [Hz]"),
                ("step_length_m", "step length [m]"),
                ("interleg_at_heelstrike_rad", "interleg at heel strike [rad]"))
SWEEP_MAX_LINES = 8


def plot_sweep(path: Path, result: SweepResult, params: MaxParams) -> Path:
    """Gait figures against the first swept parameter, one line per value of the others.

    Shaded: the reference value and the issue's tolerance. Crosses: walks that fell (red) or
    stopped (orange), at their steady-gait figures when they had any."""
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
    return save_figure(fig, path)


def plot_stability(path: Path, walks: list, results: list) -> Path:
    """Deviation of the end state from the fixed point, stride by stride, for every launch
    (log scale, in units of the reference tolerances), beside the decay the largest estimated
    multiplier predicts; one panel per section (sim/studies/stability.py)."""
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
    return save_figure(fig, path)
