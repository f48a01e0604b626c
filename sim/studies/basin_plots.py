"""The basin section and the survival curves, drawn in the study's style (Fig. 12)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from maxloop.sim.loop.plots import plt, save_figure
from maxloop.sim.studies.basin import OUTCOMES, BasinResult

COLOURS = {"walks": "#b9e3b0", "survives": "#e8f1b0", "falls_forward_scuff": "#f4b6a6",
           "falls_forward": "#e07b67", "falls_backward": "#9fc3e8", "knee_collapse": "#c9a3d9",
           "stops": "#d0d0d0"}


def plot_basin(path: Path, result: BasinResult, *, max_extension_interleg_rad: float,
               reference: dict[str, Any] | None = None, prototype: dict[str, Any] | None = None,
               measured: Sequence[tuple[float, float]] = (), k: int = 0) -> Path:
    """Regions of outcome over (interleg angle, body rate), the boundary of the walking region,
    the fixed point, the line of the muscles' maximal extension, the study's end states and
    measured end states (`measured`: (interleg, body rate) pairs) as dots."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    s = result.section
    phi = np.array([s.phi(i) for i in range(s.n_interleg)])
    psid = np.array([s.psid(j) for j in range(s.n_body_rate)])
    lab = result.labels[k]
    cmap = ListedColormap([COLOURS[o] for o in OUTCOMES])
    norm = BoundaryNorm(np.arange(len(OUTCOMES) + 1) - 0.5, len(OUTCOMES))
    fig, ax = plt.subplots(figsize=(7.5, 5.8))
    ax.pcolormesh(phi, psid, lab.T, cmap=cmap, norm=norm, shading="nearest")
    good = np.isin(lab, [OUTCOMES.index("walks"), OUTCOMES.index("survives")]).astype(float)
    if 0 < good.sum() < good.size:
        ax.contour(phi, psid, good.T, levels=[0.5], colors="k", linewidths=1.4)
    walked = np.argwhere(result.walked[k])
    ax.plot(phi[walked[:, 0]], psid[walked[:, 1]], ".", ms=1.5, color="0.35", alpha=0.6,
            label=f"starts walked ({len(walked)} of {lab.size})")
    ax.axvline(max_extension_interleg_rad, color="tab:purple", ls="--", lw=1.2,
               label=f"muscles at maximal extension (interleg {max_extension_interleg_rad:.2f} rad)")
    ax.plot(result.fixed.interleg_rad, result.fixed.body_rate_rad_s, "k*", ms=13,
            label="fixed point (closed loop)")
    if reference:
        ax.plot(reference["interleg_rad"], reference["body_rate_rad_s"], "D", mfc="none", mec="k",
                ms=8, label="study, simulated end state")
    if prototype:
        (p0, ps), (r0, rs) = prototype["interleg_rad"], prototype["body_rate_rad_s"]
        ax.errorbar([p0], [r0], xerr=[ps], yerr=[rs], fmt="s", color="tab:brown", ms=5, capsize=3,
                    label="study, prototype mean ± s.d.")
    if len(measured):
        m = np.asarray(measured, float)
        ax.plot(m[:, 0], m[:, 1], "o", ms=3.5, color="tab:blue", mec="none", alpha=0.8,
                label=f"measured end states ({len(m)})")
    present = sorted(set(lab.ravel().tolist()))
    handles = [Patch(color=COLOURS[OUTCOMES[i]], label=OUTCOMES[i].replace("_", " ")) for i in present]
    leg1 = ax.legend(handles=handles, loc="upper left", fontsize=8, title="outcome", title_fontsize=8)
    ax.add_artist(leg1)
    ax.legend(loc="lower right", fontsize=7)
    ax.set_xlabel("interleg angle φ at the end of the step (rad)")
    ax.set_ylabel("body rate ψ̇ at the end of the step (rad/s)")
    ax.set_title(f"basin section at stance-leg rate ξ̇ = {s.stance_rates[k]:.3f} rad/s "
                 f"(end states {s.n_interleg}×{s.n_body_rate})", fontsize=10)
    ax.set_xlim(phi[0], phi[-1])
    ax.set_ylim(psid[0], psid[-1])
    return save_figure(fig, path)


def plot_survival(path: Path, curves: Sequence[dict[str, Any]]) -> Path:
    """One panel per disturbance: the probability of walking on against its size, with its
    Wilson 90 % interval, over phases and seeds."""
    n = len(curves)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False)
    for ax, curve in zip(axes[0], curves):
        x = np.array([p["size"] for p in curve["points"]])
        pr = np.array([p["probability"] for p in curve["points"]])
        lo = np.array([p["interval_90"][0] for p in curve["points"]])
        hi = np.array([p["interval_90"][1] for p in curve["points"]])
        ax.fill_between(x * curve["display_scale"], lo, hi, color="tab:blue", alpha=0.2, lw=0)
        ax.plot(x * curve["display_scale"], pr, "o-", color="tab:blue")
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel(f"{curve['label']} ({curve['display_unit']})")
        ax.set_ylabel(f"P(walks {curve['steps_after']} more steps)")
        ax.grid(alpha=0.3)
        for key in ("largest_survived_at_every_phase", "largest_backward_push_survived_at_every_phase"):
            worst = curve.get(key)
            if worst is not None:
                ax.axvline(worst * curve["display_scale"], color="k", ls=":", lw=1)
    return save_figure(fig, path)
