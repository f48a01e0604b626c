"""PNG plots of decoded telemetry, with the plant's ground truth overlaid when there is one."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maxloop.host.replay import Traces
from maxloop.host.telemetry import ENCODER_NAMES, IN_INNER, IN_OUTER, VALVE_NAMES


@dataclass(frozen=True)
class Truth:
    """Plant ground truth at its own sample times (simulation runs only)."""

    time_s: np.ndarray
    joints_rad: dict[str, np.ndarray]     # "hip", "inner_knee", "outer_knee" (the 2-D joints)
    body_rate_rad_s: np.ndarray | None


def plot_traces(tr: Traces, angles_rad: np.ndarray, rate_rad_s: np.ndarray, out_png: Path,
                truth: Truth | None = None, window_s: float | None = None,
                title: str = "") -> Path:
    """Joint angles, body rate, foot switches and valves over time, into one PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from maxloop.sim.loop.plots import LEG_COLOURS

    t = tr.time_s
    sel = np.ones(len(t), dtype=bool)
    if window_s is not None and len(t) and t[-1] - t[0] > window_s:
        sel = t >= t[-1] - window_s
    ts = t[sel]
    fig, axes = plt.subplots(4, 1, figsize=(11, 10), sharex=True)
    ax = axes[0]
    ax.step(ts, angles_rad[sel, 0], where="post", label=f"{ENCODER_NAMES[0]} (telemetry)")
    ax.set_ylabel("interleg angle [rad]")
    ax = axes[1]
    # one colour per leg in every plot (sim/loop/plots.py LEG_COLOURS): encoder 1 is the inner
    # knee, 2 and 3 the outer knees (docs/architecture.md)
    for k, colour, style in ((1, LEG_COLOURS["inner"], "-"), (2, LEG_COLOURS["outer"], "-"),
                             (3, LEG_COLOURS["outer"], ":")):
        ax.step(ts, angles_rad[sel, k], where="post", color=colour, ls=style,
                label=f"{ENCODER_NAMES[k]} (telemetry)")
    ax.set_ylabel("knee angles [rad]")
    axes[2].step(ts, rate_rad_s[sel], where="post", label="body rate (telemetry)")
    axes[2].set_ylabel("body rate [rad/s]")
    if truth is not None:
        tsel = (truth.time_s >= ts[0]) & (truth.time_s <= ts[-1]) if len(ts) else slice(None)
        tt = truth.time_s[tsel]
        for name, values in truth.joints_rad.items():
            leg = "inner" if name.startswith("inner") else "outer" if name.startswith("outer") else None
            axes[0 if name == "hip" else 1].plot(tt, values[tsel], "--", lw=0.9,
                                                 color=LEG_COLOURS[leg] if leg else "k",
                                                 label=f"{name} (plant truth)")
        if truth.body_rate_rad_s is not None:
            axes[2].plot(tt, truth.body_rate_rad_s[tsel], "k--", lw=0.8, label="body rate (plant truth)")
    ax = axes[3]
    ax.step(ts, ((tr.inputs[sel] & IN_OUTER) != 0) * 0.8 + 5, where="post", label="OUTER switch",
            color=LEG_COLOURS["outer"])
    ax.step(ts, ((tr.inputs[sel] & IN_INNER) != 0) * 0.8 + 4, where="post", label="INNER switch",
            color=LEG_COLOURS["inner"])
    for k, name in enumerate(VALVE_NAMES):
        ax.step(ts, ((tr.valves[sel] >> k) & 1) * 0.8 + 3 - k, where="post", label=name)
    ax.set_yticks([5, 4, 3, 2, 1, 0], ["OUTER", "INNER", *[n.upper() for n in VALVE_NAMES]])
    ax.set_xlabel("firmware time [s]")
    for a in axes[:3]:
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=7)
    fig.suptitle(title or "telemetry")
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out_png
