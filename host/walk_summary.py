"""One walk's summary.json, as `maxloop sim` and `maxloop.walk()` both make it.

- `walk_summary(result, params, target, timing)`: the summary.json of a walk (the gait, run,
  energy and fault sections of `build_summary`, the target, the calibrated figures, the PIC's
  cycle counts on the PIC target; the specific resistance of Table IV, sim/plant/resistance.py;
  docs/sim.md), before the gate's section;
- `timing_summary(...)`: summary.json's `pic_timing` from the PIC's cycle histograms.
"""
from __future__ import annotations

from typing import Any


def walk_summary(result: Any, params: Any, target: str, firmware: Any = None,
                 timing: dict | None = None) -> dict[str, Any]:
    """summary.json of a walk on `target` ("host" or "pic"; on the PIC target `firmware` is the
    PicFirmware whose cycles were timed, `timing` its `timing()` if already taken). The gate's
    section is added by the gate (`gate_run`, host/commands/sim.py), as are the sections of
    options like --until-empty."""
    from maxloop.sim.loop.report import build_summary
    from maxloop.sim.plant.gas import gas_params_of
    from maxloop.sim.plant.params import calibrated_figures
    from maxloop.sim.plant.resistance import resistance_section

    result.meta["target"] = target
    extra: list[dict] = [{"target": target, "calibrated": {
        name: {"value": value, "fitted_to": why}
        for name, (value, why) in calibrated_figures(params).items()}}]
    if target == "pic" and firmware is not None:
        timing = timing if timing is not None else firmware.timing()
        extra.append({"pic_timing": timing_summary(timing, firmware.tick_tcy,
                                                   firmware.tick_tcy * firmware.ticks_per_control)})
    summary = build_summary(result, extra=extra)
    summary.update(resistance_section(summary, gas_params_of(params), params.gait.specific_resistance))
    return summary


# What each cycle count is held against: the fast tick (the ISR must end before the next
# one) and the control period (the tick and its period's interrupts must fit in 1 ms).
def percentile(hist: dict, q: float) -> int:
    """The smallest cycle count with at least a fraction q of the samples at or below it."""
    total = sum(hist.values())
    run = 0
    for cycles in sorted(hist, key=int):
        run += hist[cycles]
        if run >= q * total:
            return int(cycles)
    return 0


def timing_summary(timing: dict, tick_tcy: int, period_tcy: int) -> dict:
    """summary.json's pic_timing: per measure count, mean, median, 99th and 99.9th percentile,
    worst, budget and headroom, in cycles (the histograms go to pic_timing.json); the
    overrun count; the build's bounds (resources.json) beside the observed worst."""
    from maxloop.firmware.pic import build_bounds

    budgets = {"isr": tick_tcy, "control_tick": period_tcy, "busy_per_period": period_tcy,
               "response": period_tcy}
    bounds = build_bounds()
    out: dict = {name: {"count": t["count"], "mean_cycles": t["mean"],
                        "p50_cycles": percentile(t["histogram"], 0.5),
                        "p99_cycles": percentile(t["histogram"], 0.99),
                        "p999_cycles": percentile(t["histogram"], 0.999),
                        "worst_cycles": t["worst"], "budget_cycles": budgets[name],
                        "bound_cycles": bounds.get(name),
                        "headroom_cycles": budgets[name] - t["worst"]}
                 for name, t in timing.items() if name in budgets}
    out["overruns"] = timing.get("overruns", 0)
    return out
