"""The injected-fault report as rows: one per figure, one value per fault (docs/faults.md).

Printed by `maxloop sim` (host/commands/sim.py, a table that fits the terminal) and shown on
the report page (host/report_html.py), from summary.json's `faults` list.
"""
from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

FIGURES: tuple[tuple[str, Callable[[Mapping[str, Any]], str]], ...] = (
    ("at", lambda r: f"{r['at_s']:g} s" if r["injected"] else "never (the walk ended before)"),
    ("detected", lambda r: "yes" if r["detected"] else "no"),
    ("after", lambda r: "-" if r["time_to_detect_s"] is None else f"{r['time_to_detect_s']:.3f} s"),
    ("fault code", lambda r: r["fault_code"] or "-"),
    ("firmware at the end", lambda r: f"{r['firmware_state_end']} / {r['firmware_fault_end']}"),
    ("valves at the end", lambda r: "all off (safe)" if r["safe_state_end"] else f"0x{r['valves_end']:x}"),
)


def fault_rows(report: Sequence[Mapping[str, Any]]) -> list[tuple[str, list[str]]]:
    """(figure, [its value for each fault]) for every figure of FIGURES."""
    return [(label, [value(r) for r in report]) for label, value in FIGURES]


def how_it_ended(summary: Mapping[str, Any]) -> str:
    return ("the walk fell (" + str(summary.get("fall_kind")) + f") at {summary.get('fall_time_s') or 0:.2f} s"
            if summary.get("fell") else f"the walk walked on: {summary.get('steps')} steps")
