"""What `maxloop fit` writes and prints (docs/fit.md): fit.json, fit.csv, fitted.toml, fit.png,
and the two tables (the parameters, the residuals per figure)."""
from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from maxloop.core.errors import UserError, os_error
from maxloop.host.fit import FitResult
from maxloop.host.fit_screen import MAX_INFLATION, Screening
from maxloop.host.step_figures import PHASE_POINTS, SCALARS, STANCES, TRACES, UNITS

JSON_NAME, CSV_NAME, TOML_NAME, PNG_NAME = "fit.json", "fit.csv", "fitted.toml", "fit.png"


def _clean(value: Any) -> Any:
    """nan and inf as None (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return _clean(value.item())
    return value


def fit_document(result: FitResult) -> dict:
    """The content of fit.json (docs/fit.md, "fit.json")."""
    lsq = result.lsq
    params = []
    for i, p in enumerate(result.parameters):
        params.append({
            "name": p.name, "start": p.start, "value": float(result.values[i]),
            "sd": float(result.sd[i]), "step": p.step,
            "sd_iid": float(math.sqrt(abs(lsq.covariance_iid_z[i, i])) * p.step),
            "determined": bool(lsq.determined[i]),
        })
    log = result.log
    return _clean({
        "format": 1,
        "log": {"directory": str(log.directory), "kind": log.kind, "steps_seen": log.steps_total,
                "steps_fitted": log.figures.steps,
                "steps_per_stance": {leg: log.figures.steps_on(leg) for leg in STANCES}},
        "settings": result.settings,
        "parameters": params,
        "names": [p.name for p in result.parameters],
        "covariance": result.covariance,
        "correlation": result.correlation,
        "fit": {"converged": lsq.converged, "stop_reason": lsq.stop_reason,
                "iterations": len(lsq.iterations) - 1, "walks": result.walks,
                "wall_s": round(result.wall_s, 2),
                "cost_start": lsq.start_cost, "cost": lsq.cost, "residuals": len(lsq.residuals),
                "dof": lsq.dof, "s2": lsq.s2, "misfit": lsq.misfit,
                "probe_costs": lsq.probe_costs,
                "jacobian_steps": [float(h) for h in lsq.jacobian_steps_z],
                "history": [{"iteration": it.iteration, "cost": it.cost,
                             "values": [p.value(z) for p, z in zip(result.parameters, it.z)],
                             "damping": it.damping} for it in lsq.iterations]},
        "identifiability": identifiability_document(result),
        "residuals": result.residuals_by_figure(),
        "phase": list(result.log.figures.phase),
        "figures": {"log": log.figures.as_dict(), "start_model": result.start_figures.as_dict(),
                    "fitted_model": result.fitted_figures.as_dict()},
    })


def identifiability_document(result: FitResult) -> dict:
    """fit.json's `identifiability` (docs/fit.md, "Identifiability")."""
    ident, params = result.identifiability, result.parameters
    per_sd = [v * ident.direction_sd_steps * p.step for v, p in zip(ident.direction, params)]
    return {
        "parameters": [{"name": p.name, "sd_steps": float(ident.sd_steps[i]),
                        "conditional_sd_steps": float(ident.conditional_sd_steps[i]),
                        "inflation": float(ident.inflation[i]), "verdict": ident.verdicts[i]}
                       for i, p in enumerate(params)],
        "worst_direction": {"z": ident.direction.tolist(), "sd_steps": ident.direction_sd_steps,
                            "per_sd": dict(zip([p.name for p in params], per_sd))},
        "profile": [{"t_sd": pt.t_sd, "values": [p.value(z) for p, z in zip(params, pt.z)],
                     "cost": pt.cost, "linear_cost": pt.linear_cost} for pt in ident.profile],
    }


def write_fit(out_dir: Path, result: FitResult, params_path: Path) -> list[Path]:
    """fit.json, fit.csv, fitted.toml (the parameter file with the fitted values) and
    fit.png into `out_dir`; returns the files written."""
    doc = fit_document(result)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        js = out_dir / JSON_NAME
        js.write_text(json.dumps(doc, indent=2) + "\n")
        cs = out_dir / CSV_NAME
        with cs.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["name", "start", "value", "sd", "step", "determined"])
            for p in doc["parameters"]:
                w.writerow([p["name"], p["start"], p["value"], "" if p["sd"] is None else p["sd"],
                            p["step"], p["determined"]])
        toml = out_dir / TOML_NAME
        fitted = {p.name: float(v) for p, v in zip(result.parameters, result.values)}
        text = with_values(params_path.read_text(encoding="utf-8"), fitted, note="fitted by maxloop fit")
        toml.write_text(marked_calibrated(text, fitted, f"fitted by maxloop fit to {result.log.directory}"),
                        encoding="utf-8")
        png = plot_fit(out_dir / PNG_NAME, result)
    except OSError as err:
        raise os_error(err, f"cannot write the fit to {out_dir}: {err.strerror}",
                        "give a writable --out directory") from None
    return [js, cs, toml, png]


def with_values(text: str, values: Mapping[str, float], note: str = "") -> str:
    """A parameter file's text with `values` (dotted name -> number) put in place: the line
    `key = ...` of the section, its comment kept (and `note` put before it). Layout, comments
    and every other line stay as they were."""
    for name, value in values.items():
        *path, key = name.split(".")
        section = ".".join(path)
        head = re.search(rf"^\[{re.escape(section)}\][^\n]*$", text, re.M)
        if head is None:
            raise ValueError(f"no section [{section}]")
        nxt = re.compile(r"^\[", re.M).search(text, head.end())
        end = nxt.start() if nxt else len(text)
        line = re.compile(rf"^({re.escape(key)}[ \t]*=[ \t]*)([^#\n]*?)([ \t]*)(#[^\n]*)?$", re.M).search(text, head.end(), end)
        if line is None:
            raise ValueError(f"no {key} in [{section}]")
        comment = line.group(4) or ""
        if note:
            comment = f"# {note}" + (f"; {comment[1:].strip()}" if comment else "")
        new = f"{line.group(1)}{value!r}" + (f"    {comment}" if comment else "")
        text = text[:line.start()] + new + text[line.end():]
    return text


def marked_calibrated(text: str, names: Mapping[str, float], why: str) -> str:
    """The file's `[calibrated]` section (docs/plant.md, "Calibrated figures") with every name
    in `names` set to `why`; nothing if the file has no such section (a file of published
    figures only stays one)."""
    head = re.search(r"^\[calibrated\][^\n]*\n", text, re.MULTILINE)
    if head is None:
        return text
    for name in names:
        line = re.compile(rf'^"{re.escape(name)}"[ \t]*=[^\n]*$', re.MULTILINE)
        entry = f'"{name}" = {json.dumps(why)}'
        nxt = re.compile(r"^\[", re.MULTILINE).search(text, head.end())
        found = line.search(text, head.end(), nxt.start() if nxt else len(text))
        if found:
            text = text[:found.start()] + entry + text[found.end():]
        else:
            text = text[:head.end()] + entry + "\n" + text[head.end():]
    return text


# ---- the printed report --------------------------------------------------------------------
def parameter_table(result: FitResult) -> tuple[str, list, list]:
    """(title, headers, rows) of the fitted values, for host/output.py print_fitted."""
    title = (f"fit to {result.log.directory} ({result.log.figures.steps} steps after "
             f"{result.log.figures.skipped_steps} launch steps)")
    headers = [(col, "left" if col == "parameter" else "right")
               for col in ("parameter", "start", "fitted", "± 1 s.d.", "change")]
    rows = []
    for i, p in enumerate(result.parameters):
        v, sd = float(result.values[i]), float(result.sd[i])
        change = f"{100 * (v - p.start) / abs(p.start):+.2f} %" if p.start else f"{v - p.start:+.4g}"
        rows.append(([p.name, f"{p.start:.6g}", f"{v:.6g}",
                      f"{sd:.3g}" if math.isfinite(sd) else "[red]not determined[/red]", change], None))
    return title, headers, rows


def residual_table(result: FitResult) -> tuple[str, list, list]:
    """(title, headers, rows) of the figures, log against model, for print_fitted; a figure
    of one section reads `name .inner` on its own line, so two rows never read the same."""
    title = ("figures: the log against the model (residual in the log's standard errors; "
             "a trace: rms over its phases)")
    headers = [(col, "left" if col == "figure" else "right")
               for col in ("figure", "log", "start model", "fitted model", "residual start",
                           "residual fitted")]
    rows = []
    for key, d in result.residuals_by_figure().items():
        name, _, part = key.rpartition(".")
        if not name:
            name, part = part, ""
        unit = UNITS[name]
        label = f"{name} .{part} ({unit})" if part else f"{name} ({unit})"
        if d["points"] == 1:
            rows.append(([label, f"{d['log']:.4f} ± {d['log_se']:.4f}",
                          f"{d['start_model']:.4f}", f"{d['fitted_model']:.4f}",
                          f"{d['residual_start']:+.1f}", f"{d['residual']:+.1f}"], None))
        else:
            rms0 = math.sqrt(d["sum_sq_start"] / d["points"])
            rms = math.sqrt(d["sum_sq"] / d["points"])
            rows.append(([f"{label} trace", f"{d['points']} phases", "", "", f"{rms0:.1f}",
                          f"{rms:.1f}"], None))
    return title, headers, rows


def identifiability_table(result: FitResult) -> tuple[str, list, list]:
    """(title, headers, rows) of what the figures determine, for print_fitted."""
    ident = result.identifiability
    title = ("what the figures determine (s.d. in finite-difference steps; conditional: "
             "were the others known)")
    headers = [(col, "left" if col in ("parameter", "verdict") else "right")
               for col in ("parameter", "s.d. [steps]", "conditional", "inflation", "verdict")]
    rows = [([p.name, f"{ident.sd_steps[i]:.3g}", f"{ident.conditional_sd_steps[i]:.3g}",
              f"{ident.inflation[i]:.2f}", ident.verdicts[i]], None)
            for i, p in enumerate(result.parameters)]
    return title, headers, rows


def identifiability_lines(result: FitResult) -> list[str]:
    ident = result.identifiability
    doc = identifiability_document(result)
    parts = ", ".join(f"{v:+.3g} {name}" for name, v in doc["worst_direction"]["per_sd"].items()
                      if abs(v) > 0)
    sd = ident.direction_sd_steps
    head = ("worst-determined direction (1 s.d. = " + parts + ")" if math.isfinite(sd)
            else "a direction the figures do not see (one step: " + parts + ")")
    prof = "; ".join(f"{pt.t_sd:+g}: {pt.cost:.1f} (linear {pt.linear_cost:.1f})"
                     for pt in ident.profile)
    return [head, f"cost along it, at so many s.d.: {prof}"]


def screening_table(screening: Screening) -> tuple[str, list, list]:
    """(title, headers, rows) of the default set's screening, for print_fitted: every
    candidate's s.d. and inflation with all of them, and why one was left out."""
    first = screening.rounds[0]
    title = (f"the default set: the candidates the figures determine at the start (s.d. under 1 "
             f"step, inflation at most {MAX_INFLATION:g}; docs/fit.md)")
    headers = [(col, "right" if col in ("s.d. [steps]", "inflation") else "left")
               for col in ("candidate", "s.d. [steps]", "inflation", "fitted")]
    rows = [([name, f"{first.sd_steps[i]:.3g}", f"{first.inflation[i]:.2f}",
              "yes" if i in screening.kept else "left out: " + screening.why_left_out(i)], None)
            for i, name in enumerate(screening.names)]
    return title, headers, rows


def screening_document(screening: Screening | None) -> dict | None:
    """fit.json's `screening` (docs/fit.md, "The default fitted set"); None under --fit."""
    if screening is None:
        return None
    from maxloop.host.fit_identify import DETERMINED_SD_STEPS
    return _clean({
        "rule": {"sd_steps_below": DETERMINED_SD_STEPS, "inflation_at_most": MAX_INFLATION},
        "candidates": list(screening.names),
        "fitted": [screening.names[i] for i in screening.kept],
        "left_out": {screening.names[i]: screening.why_left_out(i)
                     for i in range(len(screening.names)) if i not in screening.kept},
        "rounds": [{"names": [screening.names[i] for i in rnd.indices],
                    "sd_steps": list(rnd.sd_steps), "inflation": list(rnd.inflation),
                    "left_out": None if rnd.left_out is None else screening.names[rnd.left_out]}
                   for rnd in screening.rounds],
        "walks": screening.walks,
    })


def summary_lines(result: FitResult) -> list[str]:
    lsq = result.lsq
    return [
        f"cost {lsq.start_cost:.1f} -> {lsq.cost:.1f} over {len(lsq.residuals)} residuals "
        f"({lsq.dof} degrees of freedom); misfit factor {lsq.misfit:.2f}",
        f"{'converged' if lsq.converged else 'not converged'}: {lsq.stop_reason}; "
        f"{len(lsq.iterations) - 1} iterations, {result.walks} walks in {result.wall_s:.1f} s",
    ]


# ---- the plot ------------------------------------------------------------------------------
TRACE_LABELS = {"interleg": "interleg, swing ahead [rad]", "swing_knee": "swing knee [rad]",
                "body_rate": "body rate [rad/s]"}


def plot_fit(path: Path, result: FitResult) -> Path:
    """Row 1: each scalar figure's residual in standard errors, start and fitted. Rows 2-4:
    the mean trace per stance leg, the log's with its 2 s.e. band, the start (dashed) and
    the fitted model (solid)."""
    from maxloop.sim.loop.plots import plt, save_figure

    res = result.residuals_by_figure()
    fig = plt.figure(figsize=(12, 13))
    grid = fig.add_gridspec(1 + len(TRACES), 2)
    ax = fig.add_subplot(grid[0, :])
    keys = [f"{n}.{leg}" for n in SCALARS for leg in STANCES if f"{n}.{leg}" in res]
    x = np.arange(len(keys))
    ax.bar(x - 0.2, [res[k]["residual_start"] for k in keys], 0.4, color="0.7", label="start")
    ax.bar(x + 0.2, [res[k]["residual"] for k in keys], 0.4, color="C0", label="fitted")
    ax.axhspan(-2, 2, color="0.93", zorder=0)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(x, [k.replace("_rad_s", "").replace("_rad", "").replace("_s.", ".") for k in keys],
                  rotation=20, ha="right", fontsize=8)
    ax.set_yscale("symlog", linthresh=2)
    ax.set_ylabel("model - log [log s.e.]")
    ax.set_title(f"per-step figures ({result.log.figures.steps} steps of {result.log.directory}); "
                 "shaded: within 2 s.e.")
    ax.legend(fontsize=8)
    phase = np.asarray(result.log.figures.phase)
    for row, name in enumerate(TRACES, start=1):
        for col, leg in enumerate(STANCES):
            ax = fig.add_subplot(grid[row, col])
            key = f"{name}.{leg}"
            log_sum = result.log.figures.summary()[key]
            m, e = np.asarray(log_sum[0]), np.asarray(log_sum[1])
            ax.fill_between(phase, m - 2 * e, m + 2 * e, color="0.8", label="log ± 2 s.e.")
            ax.plot(phase, m, "k.", ms=4, label="log mean")
            ax.plot(phase, np.asarray(result.start_figures.summary()[key][0]), "C1--", lw=1,
                    label="start model")
            ax.plot(phase, np.asarray(result.fitted_figures.summary()[key][0]), "C0-", lw=1.5,
                    label="fitted model")
            ax.set_ylabel(TRACE_LABELS[name])
            ax.set_title(f"{leg} stance", fontsize=9)
            if row == len(TRACES):
                ax.set_xlabel(f"phase of the step (strike to strike, {PHASE_POINTS} points)")
            if row == 1 and col == 0:
                ax.legend(fontsize=7)
    return save_figure(fig, path)
