"""report.html: one self-contained page per run (docs/report.md).

The page holds, with every image embedded as a data: URI (it opens from anywhere, offline,
as a single file): the verdict (the gate of summary.json and any fall), the gait figures
against the study's with each tolerance's verdict (ok / MISS, as the terminal prints it; a
figure with a reference and no tolerance shows how far it is from the study's), the
calibration note (the figures fitted, not the study's), the faults (fall, scuffs, stop,
firmware fault, encoder errors) and the table of injected faults, a timeline of the valves,
foot switches and firmware state over the last steps (an inline SVG from the truth trace, truth/), the
animation (walk.gif), the plots (traces.png, stick.png), and the provenance of run.json. A small script marks on <body> how many images decoded
(`data-images-loaded` of `data-images-total`) and any script error (`data-errors`), so a
headless browser can check the page (tests/test_report_html.py).
"""
from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path
from typing import Any, Mapping

from maxloop.sim.loop.trace import write_atomic
from maxloop.sim.loop.report import GAIT_ROWS, lookup, reference_of
from maxloop.sim.plant.params import MaxParams

IMAGES = (("walk.gif", "image/gif", "the walk (last seconds of the run)"),
          ("traces.png", "image/png", "traces over four steady steps"),
          ("stick.png", "image/png", "stick figures through one steady step"))
STYLE = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:.2em .6em}
td.n{text-align:right;font-variant-numeric:tabular-nums}.bad{color:#b00020;font-weight:bold}
.ok{color:#1b5e20;font-weight:bold}img{max-width:100%;border:1px solid #ddd}.off{color:#8a5a00}
pre{background:#f6f6f6;padding:.5em;overflow:auto;font-size:85%}
"""
CHECK_SCRIPT = """
window.__errors = [];
window.addEventListener('error', function (e) { window.__errors.push(String(e.message || e)); });
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img'), ok = 0;
  for (var i = 0; i < imgs.length; i++) { if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++; }
  document.body.setAttribute('data-images-total', imgs.length);
  document.body.setAttribute('data-images-loaded', ok);
  document.body.setAttribute('data-errors', window.__errors.join(' | '));
  document.body.setAttribute('data-ready', '1');
});
"""


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return str(value) if isinstance(value, int) else f"{value:.{digits}f}"
    return html.escape(str(value))


def _figures(summary: Mapping[str, Any], params: MaxParams) -> str:
    from maxloop.sim.plant.energy import energy_table_rows

    rows = ["<tr><th>figure</th><th>simulated</th><th>reference</th><th>tolerance</th><th>unit</th></tr>"]
    for label, key, ref, unit, digits in GAIT_ROWS:
        value = lookup(summary, key)
        ref_value = getattr(getattr(params, ref[0]), ref[1]) if ref else None
        tol = reference_of(params, key)
        cls, tol_text = "", ""
        if tol is not None:
            tol_text = f"±{tol[1]:g}"
            if isinstance(value, (int, float)):
                miss = abs(value - tol[0]) > tol[1]
                cls = " bad" if miss else " ok"
                tol_text += " <span class='bad'>MISS</span>" if miss else " <span class='ok'>ok</span>"
        elif isinstance(value, (int, float)) and isinstance(ref_value, (int, float)) and ref_value:
            # no tolerance to hold it to: how far it is from the study's, for the reader to judge
            tol_text = (f"none; <span class='off'>{100 * (value - ref_value) / abs(ref_value):+.0f} %</span> "
                        "of the study's")
        rows.append(f"<tr><td>{html.escape(label)}</td><td class='n{cls}'>{_fmt(value, digits)}</td>"
                    f"<td class='n'>{_fmt(ref_value, digits)}</td><td class='n'>{tol_text}</td>"
                    f"<td>{html.escape(unit)}</td></tr>")
    for label, value, ref_value, unit, digits in energy_table_rows(summary):
        rows.append(f"<tr><td>{html.escape(label)}</td><td class='n'>{_fmt(value, digits)}</td>"
                    f"<td class='n'>{_fmt(ref_value, digits)}</td><td></td><td>{html.escape(unit)}</td></tr>")
    return "<table>" + "".join(rows) + "</table>"


def _faults(summary: Mapping[str, Any]) -> str:
    fw = summary.get("firmware") or {}
    items = []
    if summary.get("fell"):
        items.append(f"fell: {_fmt(summary.get('fall_kind'))} at {_fmt(summary.get('fall_time_s'), 2)} s")
    if summary.get("stopped_time_s") is not None:
        items.append(f"stopped at {_fmt(summary.get('stopped_time_s'), 2)} s")
    if summary.get("scuffs"):
        items.append(f"{summary['scuffs']} scuffs")
    if fw.get("fault") not in (None, "NONE"):
        items.append(f"firmware fault {_fmt(fw.get('fault'))} (state {_fmt(fw.get('state'))})")
    if any(fw.get("encoder_errors") or []):
        items.append(f"encoder errors {fw['encoder_errors']}")
    if not items:
        return "<p class='ok' id='faults'>none: no fall, no scuff, no stop, no firmware fault</p>"
    return "<ul class='bad' id='faults'>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>"


def _fault_table(summary: Mapping[str, Any]) -> str:
    """The injected faults (host/fault_rows.py), as `maxloop sim` prints them."""
    from maxloop.host.fault_rows import fault_rows, how_it_ended
    report = summary.get("faults") or []
    if not report:
        return "<p id='fault-table'>no fault injected (--inject)</p>"
    head = "<tr><th></th>" + "".join(f"<th><code>{html.escape(r['fault'])}</code></th>" for r in report) + "</tr>"
    rows = "".join(f"<tr><td>{html.escape(label)}</td>" + "".join(f"<td>{html.escape(v)}</td>" for v in values)
                   + "</tr>" for label, values in fault_rows(report))
    return f"<table id='fault-table'>{head}{rows}</table><p>{html.escape(how_it_ended(summary))}</p>"


def _calibration(summary: Mapping[str, Any], params: MaxParams) -> str:
    """The calibration note: which figures of the parameter file are fitted, not the study's."""
    cal = summary.get("calibrated") or {}
    if not cal:
        return "<p id='calibration'>none: every figure is the study's</p>"
    items = "".join(f"<li><code>{html.escape(name)} = {c['value']:g}</code>: {html.escape(str(c['fitted_to']))}</li>"
                    for name, c in cal.items())
    return (f"<div id='calibration'><p>calibrated, not the study's figures ({html.escape(str(params.source))}, "
            f"[calibrated]):</p><ul>{items}</ul></div>")


TIMELINE_S = 4.0          # the last seconds of the run on the timeline
TIMELINE_ROWS = (("FRONT", "valves", 0), ("BACK", "valves", 1), ("LATCH_OUTER", "valves", 2),
                 ("LATCH_INNER", "valves", 3), ("outer switch", "inputs", 0), ("inner switch", "inputs", 1))


def _intervals(on, t) -> list[tuple[float, float]]:
    """(start, end) of each run of True in `on` over times `t`."""
    import numpy as np
    edges = np.flatnonzero(np.diff(np.concatenate(([0], on.astype(int), [0]))))
    return [(float(t[a]), float(t[min(b, len(t) - 1)])) for a, b in zip(edges[::2], edges[1::2])]


def _timeline(out_dir: Path) -> str:
    """An inline SVG: the valves, the foot switches (the inputs the firmware got) and the
    firmware state over the last TIMELINE_S seconds of the truth trace."""
    import numpy as np
    from maxloop.firmware.firmware import State
    from maxloop.sim.loop.trace import find_truth, load_truth

    path = find_truth(out_dir)
    if path is None:
        return "<p id='timeline'>no truth trace</p>"
    tr = load_truth(path)
    t_all = np.asarray(tr["t_s"])
    if len(t_all) < 2:
        return "<p id='timeline'>no trace</p>"
    sel = t_all >= t_all[-1] - TIMELINE_S
    t = t_all[sel]
    t0, t1 = float(t[0]), float(t[-1])
    label_w, w, row_h = 110, 860, 18
    x = lambda v: label_w + (v - t0) / max(t1 - t0, 1e-9) * w          # noqa: E731
    parts, y = [], 0
    for name, column, bit in TIMELINE_ROWS:
        on = (np.asarray(tr[column])[sel].astype(int) >> bit & 1) == 1
        parts.append(f"<text x='4' y='{y + 13}' font-size='12'>{name}</text>")
        colour = "#f9a825" if column == "valves" else "#1565c0"
        parts += [f"<rect class='on' data-row='{name}' x='{x(a):.1f}' y='{y + 3}' width='{max(x(b) - x(a), 1):.1f}' "
                  f"height='{row_h - 6}' fill='{colour}'/>" for a, b in _intervals(on, t)]
        y += row_h
    state = np.asarray(tr["fw_state"])[sel].astype(int)
    change = np.flatnonzero(np.diff(state)) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [len(state) - 1]))
    parts.append(f"<text x='4' y='{y + 13}' font-size='12'>firmware state</text>")
    for k, (a, b) in enumerate(zip(starts, ends)):
        try:
            name = State(int(state[a])).name
        except ValueError:
            name = str(int(state[a]))
        xa, xb = x(float(t[a])), x(float(t[b]))
        parts.append(f"<rect class='state' x='{xa:.1f}' y='{y + 2}' width='{max(xb - xa, 1):.1f}' height='{row_h - 4}' "
                     f"fill='{'#c8e6c9' if k % 2 == 0 else '#a5d6a7'}' stroke='#666' stroke-width='0.5'>"
                     f"<title>{name} {t[a]:.2f}..{t[b]:.2f} s</title></rect>")
        if xb - xa > 8 * len(name):
            parts.append(f"<text x='{xa + 3:.1f}' y='{y + 13}' font-size='10'>{name}</text>")
    y += row_h
    for k in range(int(np.ceil(t0)), int(np.floor(t1)) + 1):
        parts.append(f"<line x1='{x(k):.1f}' x2='{x(k):.1f}' y1='0' y2='{y}' stroke='#bbb' stroke-width='0.5'/>"
                     f"<text x='{x(k) - 8:.1f}' y='{y + 14}' font-size='11'>{k} s</text>")
    return (f"<svg id='timeline' xmlns='http://www.w3.org/2000/svg' width='{label_w + w + 10}' "
            f"height='{y + 20}' role='img'><title>valves, foot switches and firmware state, "
            f"{t0:.1f}..{t1:.1f} s</title>{''.join(parts)}</svg>")


def _verdict(summary: Mapping[str, Any]) -> str:
    gate = summary.get("gate")
    if gate is None:
        return "<p id='verdict'>no gate recorded</p>"
    lines = "".join(f"<li class='{'ok' if c['passed'] else 'bad'}'>{html.escape(c['check'])}"
                    f"{(': ' + html.escape(c['why'])) if c.get('why') else ''}</li>" for c in gate["checks"])
    word = "<span class='ok'>PASSED</span>" if gate["passed"] else "<span class='bad'>FAILED</span>"
    return f"<p id='verdict'>gate: {word}</p><ul>{lines}</ul>"


def _provenance(meta: Mapping[str, Any]) -> str:
    prov = meta.get("provenance")
    if not prov:
        return "<p>no provenance recorded in run.json</p>"
    git = prov.get("git") or {}
    fw = prov.get("firmware") or {}
    rows = [("maxloop", prov.get("maxloop_version")),
            ("git commit", f"{git.get('commit')}{' (dirty)' if git.get('dirty') else ''}"),
            ("firmware library", fw.get("library")), ("its sha256", fw.get("library_sha256")),
            ("firmware from", fw.get("rev") or fw.get("origin")),
            ("parameter file", (prov.get("params") or {}).get("path")),
            ("command line", " ".join(prov.get("command_line") or [])),
            ("Python", (prov.get("python") or {}).get("version")),
            ("created (UTC)", prov.get("created_utc"))]
    table = "".join(f"<tr><td>{k}</td><td><code>{html.escape(str(v))}</code></td></tr>" for k, v in rows)
    packages = ", ".join(f"{k} {v}" for k, v in (prov.get("packages") or {}).items() if v)
    return f"<table id='provenance'>{table}</table><p>packages: {html.escape(packages)}</p>"


def _image(path: Path, mime: str, caption: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f"<figure><img src='data:{mime};base64,{data}' alt='{html.escape(caption)}'>"
            f"<figcaption>{html.escape(path.name)}: {html.escape(caption)}</figcaption></figure>")


def render_report(out_dir: Path, params: MaxParams) -> str:
    summary = json.loads((out_dir / "summary.json").read_text())
    meta = json.loads((out_dir / "run.json").read_text())
    images = "".join(_image(out_dir / name, mime, caption) for name, mime, caption in IMAGES
                     if (out_dir / name).is_file())
    title = f"maxloop run {out_dir.name}"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{STYLE}</style><script>{CHECK_SCRIPT}</script></head>
<body><h1>{html.escape(title)}</h1>
<p>{summary.get('steps')} steps on floor <code>{html.escape(str(summary.get('floor')))}</code>, seed
{summary.get('seed')}, launch {html.escape(str(summary.get('launch')))}, {_fmt(summary.get('duration_s'), 1)} s simulated</p>
<h2>Verdict</h2>{_verdict(summary)}
<h2>Faults</h2>{_faults(summary)}
<h2>Injected faults</h2>{_fault_table(summary)}
<h2>Gait against the study</h2>{_figures(summary, params)}
<h2>Calibration</h2>{_calibration(summary, params)}
<h2>Valves, switches and firmware state: the last {TIMELINE_S:g} s</h2>{_timeline(out_dir)}
<h2>The walk</h2>{images or '<p>no images (the run was made with --no-plots)</p>'}
<h2>Provenance</h2>{_provenance(meta)}
</body></html>
"""


def write_report(out_dir: Path, params: MaxParams) -> Path:
    path = out_dir / "report.html"
    write_atomic(path, render_report(out_dir, params))
    return path
