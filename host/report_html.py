"""report.html: one self-contained page per run (docs/report.md).

The page holds, with every image embedded as a data: URI (it opens from anywhere, offline,
as a single file): the verdict (the gate of summary.json and any fall), the gait figures
against the study's with the tolerance marks, the faults (fall, scuffs, stop, firmware
fault, encoder errors), the animation (walk.gif), the plots (traces.png, stick.png), and the
provenance of run.json. A small script marks on <body> how many images decoded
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
.ok{color:#1b5e20;font-weight:bold}img{max-width:100%;border:1px solid #ddd}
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
                cls = " bad" if abs(value - tol[0]) > tol[1] else " ok"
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
<h2>Gait against the study</h2>{_figures(summary, params)}
<h2>The walk</h2>{images or '<p>no images (the run was made with --no-plots)</p>'}
<h2>Provenance</h2>{_provenance(meta)}
</body></html>
"""


def write_report(out_dir: Path, params: MaxParams) -> Path:
    path = out_dir / "report.html"
    write_atomic(path, render_report(out_dir, params))
    return path
