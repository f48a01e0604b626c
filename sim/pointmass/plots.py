"""PNG plots of the point-mass model: one step of a gait, slices of the basin, the k sweep's
bifurcation diagram. The commands (host/commands/pointmass.py) only name the file."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from maxloop.core.errors import UserError  # noqa: E402
from maxloop.sim.pointmass.params import PointMassParams  # noqa: E402
from maxloop.sim.pointmass.stepmap import step  # noqa: E402


def save(fig: Any, path: Path) -> Path:
    """Write the PNG (making its folder), free the figure; an unwritable place is a UserError."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120, bbox_inches="tight")
    except OSError as err:
        raise UserError(f"cannot write {path}: {err.strerror}", "choose a writable path") from None
    finally:
        plt.close(fig)
    return path


def plot_step(path: Path, state: Any, p: PointMassParams) -> Path:
    """One step of the gait from `state` (just after heel strike): angles and foot height."""
    _, (ts, xs) = step(state, p, trajectory=True)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(ts, xs[0], label="theta (stance leg)")
    ax.plot(ts, xs[1], label="phi (interleg)")
    ax.plot(ts, 0.5 * xs[1] - xs[0], label="psi (body)")
    ax.plot(ts, np.cos(xs[0]) - np.cos(xs[0] - xs[1]), "--", label="swing foot height")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("time [sqrt(l/g)]")
    ax.set_ylabel("angle [rad] / height [l]")
    ax.set_title(f"one step of the period-one gait (k={p.hip_spring}, slope={p.slope_rad})")
    ax.legend()
    return save(fig, path)


def plot_basin(path: Path, b: Any, z_star: Any) -> Path:
    """Three slices of the cell-mapped basin through the fixed point's cell."""
    grid = b.grid
    ins = b.in_basin
    c = np.unravel_index(max(grid.cell_of(z_star), 0), grid.shape)
    labels = ("theta0 [rad]", "theta0_rate", "phi0_rate")
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    for ax, (i, j, k) in zip(axes, ((0, 1, 2), (0, 2, 1), (1, 2, 0))):
        sl = [slice(None)] * 3
        sl[k] = c[k]
        img = ins[tuple(sl)]
        if i > j:
            img = img.T
        ext = [grid.axes[i][0], grid.axes[i][1], grid.axes[j][0], grid.axes[j][1]]
        ax.imshow(img.T, origin="lower", extent=ext, aspect="auto", cmap="Greens", vmin=0, vmax=1.3)
        ax.plot(z_star[i], z_star[j], "r+", ms=12, mew=2)
        ax.set_xlabel(labels[i])
        ax.set_ylabel(labels[j])
        ax.set_title(f"slice {labels[k]} = {grid.centres(k)[c[k]]:.3f}")
    fig.suptitle(f"basin of attraction (green), fixed point +, {100 * b.fraction:.1f} % of the grid")
    return save(fig, path)


def plot_bifurcation(path: Path, r: Any) -> Path:
    """The k sweep: attractor samples, the continued period-one cycle, where it loses stability."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for pt in r.points:
        if pt.attractor and pt.attractor.fell is None:
            ax.plot([pt.value] * len(pt.attractor.theta0_samples), pt.attractor.theta0_samples, "k.", ms=2)
    kk = [pt.value for pt in r.points if pt.gait]
    th = [pt.gait.theta0_rad for pt in r.points if pt.gait]
    st = [pt.gait.stable for pt in r.points if pt.gait]
    ax.plot(kk, th, "-", color="0.7", lw=1, label="period-one cycle (continued)")
    ax.plot([k for k, s_ in zip(kk, st) if not s_], [v for v, s_ in zip(th, st) if not s_], "x",
            color="r", ms=4, label="period one unstable")
    if r.k_period_one_lost:
        ax.axvline(r.k_period_one_lost, color="r", lw=0.5)
    if r.k_lowest_walking:
        ax.axvline(r.k_lowest_walking, color="b", lw=0.5, label="lowest k that walks")
    ax.set_xlabel("hip spring k")
    ax.set_ylabel("theta0 after heel strike [rad]")
    ax.set_title("bifurcation diagram")
    ax.legend(fontsize=8)
    return save(fig, path)
