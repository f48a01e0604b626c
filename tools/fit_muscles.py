"""Fit the five uncertain muscle figures (and the body CoM) to the study's published gait.

Run: .venv/bin/python tools/fit_muscles.py [--walk S] [--fit [--with-com] [--clearance M]] [--fastest N]
     [--search N [--box NAME=LO:HI] [--rank cost|margin] [--out PATH] [--write-best PATH]]
     [--basin K [--hold body,stance,swing]] [--end-state-table-v]

`maxloop fit` fits the model to a recorded walk (docs/fit.md). The study's robot left no log,
only its published gait figures, so this tool fits those, with the same fitting code: the
Levenberg-Marquardt of sim/studies/least_squares.py, its walks in parallel on the studies'
executor. Every walk is the real closed loop (sim/loop/cosim.py: the firmware library in
lockstep with the plant); the gait figures are those of sim/loop/gait.py over the steps after
the first few. The residuals are the errors to [gait] and [end_state_sim], each over the
issue's tolerance, and penalties (body pitch, clearance, step scatter); a walk that falls or
stops cannot be compared (docs/plant.md, "Muscle fit").
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from maxloop.core.errors import UserError  # noqa: E402
from maxloop.sim.plant.params import MaxParams, load_params  # noqa: E402
from maxloop.sim.loop.report import reference_of  # noqa: E402

FIGURES = ("stiffness_per_mpa_n_m", "end_stiffness_n_m", "preload_m", "end_damping_n_s_m",
           "fill_time_constant_s")
BOUNDS = {"stiffness_per_mpa_n_m": (3e3, 1e5), "end_stiffness_n_m": (5e3, 1e6),
          "preload_m": (0.002, 0.08), "end_damping_n_s_m": (5.0, 1e4),
          "fill_time_constant_s": (0.05, 0.5), "com_forward_m": (-0.03, 0.03)}
FIT_WALK_S = 20.0
FIT_SKIP_STEPS = 6
# --clearance: a least swing-foot clearance the fit aims at (m; 0: none), each mm short of it
# weighing as much as one tolerance of a gait figure (docs/plant.md, "The foot")
CLEARANCE_TARGET_M = 0.0
CLEARANCE_SCALE_M = 0.001
# --end-state-table-v: the end state's two rates weighed at the tolerances of issue 23 item 2
# (Table V's simulation column, -0.58 rad/s +- 15 % and 1.04 rad/s +- 10 %) instead of the body
# rate's gait tolerance and half the interleg rate's error over 0.6 rad/s
END_STATE_AT_TABLE_V = False
TABLE_V_SIM_FRACTION = {"interleg_rate_rad_s": 0.15, "body_rate_rad_s": 0.10}
# finite-difference steps, as for maxloop fit (host/fit.py): 3 % of the value, the CoM 0.5 mm
RELATIVE_STEP = 0.03
COM_STEP_M = 0.0005


def with_figures(p: MaxParams, x: dict[str, float]) -> MaxParams:
    fit = dataclasses.replace(p.muscle_fit, **{k: v for k, v in x.items() if k in FIGURES})
    body = p.body
    if "com_forward_m" in x:
        body = dataclasses.replace(body, com_forward_m=x["com_forward_m"])
    return p.replace(muscle_fit=fit, body=body)


def end_state_tolerance(p: MaxParams, name: str) -> float:
    """Item 2's tolerance of an end-state rate of [end_state_sim], rad/s."""
    return TABLE_V_SIM_FRACTION[name] * abs(getattr(p.end_state_sim, name))


def residuals(p: MaxParams, g: dict[str, float], duration_s: float = FIT_WALK_S) -> np.ndarray | None:
    """Gait errors in units of the issue's tolerances and the penalties; None for a walk that
    fell, stopped or took too few steps to compare."""
    need = int(duration_s * p.gait.step_frequency_hz * 0.8)
    if g["fell"] or g["steps"] < need or "step_length_m" not in g:
        return None
    end = p.end_state_sim

    def miss(figure: str, summary_key: str) -> float:
        ref, tolerance = reference_of(p, summary_key)
        return (g[figure] - ref) / tolerance

    if END_STATE_AT_TABLE_V:
        # the end state at Table V's simulation column: each rate over its own tolerance there
        body_rate = (g["body_rate_rad_s"] - end.body_rate_rad_s) / end_state_tolerance(p, "body_rate_rad_s")
        interleg_rate = ((g["interleg_rate_rad_s"] - end.interleg_rate_rad_s)
                         / end_state_tolerance(p, "interleg_rate_rad_s"))
    else:
        body_rate = miss("body_rate_rad_s", "end_state.body_rate_rad_s")
        interleg_rate = 0.5 * ((g["interleg_rate_rad_s"] - end.interleg_rate_rad_s) / 0.6)
    clearance = ([max(0.0, CLEARANCE_TARGET_M - g["min_clearance_m"]) / CLEARANCE_SCALE_M]
                 if CLEARANCE_TARGET_M > 0.0 else [])
    return np.array([
        miss("step_length_m", "step_length_m"),
        miss("step_frequency_hz", "step_frequency_hz"),
        miss("speed_m_s", "speed_m_s"),
        miss("interleg_at_heelstrike_rad", "interleg_at_heelstrike_rad"),
        body_rate,
        (miss("knee_extension_s", "knee_extension_s")
         if math.isfinite(g["knee_extension_s"]) else 5.0),
        interleg_rate,
        max(0.0, g["pitch_max_rad"] - p.gait.body_pitch_max_rad) / 0.05,
        max(0.0, 0.002 - g["min_clearance_m"]) / 0.002,
        g["step_length_sd_m"] / 0.02,
        *clearance,
    ])


def cost(p: MaxParams, g: dict[str, float], duration_s: float = FIT_WALK_S) -> float:
    """The sum of squared residuals; a fall or a stop costs more than any miss."""
    r = residuals(p, g, duration_s)
    if r is not None:
        return float(r @ r)
    need = int(duration_s * p.gait.step_frequency_hz * 0.8)
    return 200.0 + 100.0 * max(0, need - g["steps"]) / need


def walk_firmware(p: MaxParams, duration_s: float, launch: str = "push") -> dict[str, float]:
    """The same figures from the real loop: sim/loop/cosim.py with the firmware library."""
    from maxloop.sim.loop.cosim import Cosim
    from maxloop.sim.loop.config import load_loop_config
    from maxloop.sim.loop.spread import SOURCES

    # the deterministic walker: the fit is of the limit cycle, not of one seed's spread
    run = Cosim(p, load_loop_config().without_spread(SOURCES), launch=launch).run(max_time_s=duration_s)
    st = run.gait.steps[FIT_SKIP_STEPS:]
    g: dict = {"steps": len(run.gait.steps), "fell": run.gait.fell}
    if len(st) < 4:
        return g
    s = run.gait.summary()
    t = run.truth
    after = t["t_s"] >= st[0].start_s
    leg_to_body = t["outer_leg_angle_rad"] - t["body_angle_rad"]
    lengths = [m.length_m for m in st]
    durations = [m.duration_s for m in st]
    g.update({
        "step_length_m": float(np.mean(lengths)),
        "step_frequency_hz": float(1.0 / np.mean(durations)),
        "speed_m_s": float(np.mean([m.speed_m_s for m in st])),
        "interleg_at_heelstrike_rad": float(np.mean([m.end_interleg_rad for m in st])),
        "interleg_rate_rad_s": float(np.mean([m.end_interleg_rate_rad_s for m in st])),
        "body_rate_rad_s": float(np.mean([m.end_body_rate_rad_s for m in st])),
        "knee_extension_s": float(np.nanmean([m.knee_extension_s for m in st])),
        "step_length_sd_m": float(np.std(lengths)),
        "pitch_max_rad": float(max(max(abs(m.body_pitch_min_rad), abs(m.body_pitch_max_rad)) for m in st)),
        "min_clearance_m": float(min(m.min_clearance_m for m in st)),
        "bisection_max_rad": float(max(m.bisection_error_max_rad for m in st)),
        # how far the end region is (it begins at [muscles] leg_to_body_limit_rad)
        "leg_to_body_max_rad": float(np.max(np.abs(leg_to_body[after]))),
        "interleg_peak_rad": float(np.max(np.abs(run.truth["interleg_rad"][after]))),
        "summary": s,
    })
    return g


def evaluate(p: MaxParams, x: dict[str, float], launch: str = "push") -> tuple[float, dict]:
    q = with_figures(p, x)
    g = walk_firmware(q, FIT_WALK_S, launch)
    return cost(q, g), g


def fit(p: MaxParams, names: tuple[str, ...], max_iterations: int = 20, jobs: int | None = None,
        log=print) -> dict[str, float]:
    """Levenberg-Marquardt from the file's values (sim/studies/least_squares.py); returns the
    fitted figures and logs each with its s.d."""
    from maxloop.sim.studies.executor import Executor
    from maxloop.sim.studies.least_squares import levenberg_marquardt

    start = {n: (getattr(p.muscle_fit, n) if n in FIGURES else p.body.com_forward_m) for n in names}
    step = {n: COM_STEP_M if n == "com_forward_m" else RELATIVE_STEP * abs(start[n]) for n in names}

    def decode(z) -> dict[str, float]:
        return {n: start[n] + float(z[k]) * step[n] for k, n in enumerate(names)}

    with Executor(jobs) as ex:
        def evaluate(points, what):
            xs = [decode(z) for z in points]
            gs = ex.map(_walk_figures, [(p.source, x) for x in xs])
            return [residuals(with_figures(p, x), g) for x, g in zip(xs, gs)]

        res = levenberg_marquardt(evaluate, len(names), max_iterations=max_iterations,
                                  log=lambda it: log(f"iteration {it.iteration}: cost {it.cost:.2f} "
                                                     f"{decode(it.z)}"))
    x = decode(res.z)
    sd = res.sd_z
    for k, n in enumerate(names):
        log(f"{n} = {x[n]:.6g} +- {sd[k] * step[n]:.3g} (start {start[n]:.6g})")
    log(f"cost {res.start_cost:.2f} -> {res.cost:.2f}; {res.stop_reason}; {res.evaluations} walks")
    return x


def fastest(p: MaxParams, samples: int, seed: int = 1, jobs: int = 2, log=print) -> list[tuple]:
    """Random samples of the five figures in the fit's log box, each a 20 s walk: the fastest
    walkers that keep their body pitch within the issue's 0.2 rad (an upper bound on what the
    muscle figures alone can give at this body CoM; docs/plant.md, "Why the published CoM walks slow")."""
    from maxloop.sim.studies.executor import map_walks

    rng = np.random.default_rng(seed)
    lo, hi = np.log([BOUNDS[n][0] for n in FIGURES]), np.log([BOUNDS[n][1] for n in FIGURES])
    points = [dict(zip(FIGURES, map(float, np.exp(rng.uniform(lo, hi))))) for _ in range(samples)]
    walked = []
    for x, g in zip(points, map_walks(_walk_figures, [(p.source, x) for x in points], jobs)):
        if "step_length_m" in g and not g["fell"]:
            walked.append((g["speed_m_s"], x, g))
    upright = sorted((w for w in walked if w[2]["pitch_max_rad"] <= 0.2), key=lambda w: -w[0])
    leaning = sorted((w for w in walked if w[2]["pitch_max_rad"] > 0.2), key=lambda w: -w[0])
    log(f"{samples} samples: {len(walked)} walked 20 s without falling, {len(upright)} of them "
        f"with |body pitch| <= 0.2 rad")
    for label, group in (("upright", upright[:5]), ("leaning (pitch > 0.2 rad)", leaning[:3])):
        for v, x, g in group:
            log(f"  {label}: {v:.3f} m/s, {g['step_frequency_hz']:.3f} Hz, {g['step_length_m']:.3f} m, "
                f"pitch {g['pitch_max_rad']:.3f} rad  " + ", ".join(f"{k} {x[k]:.4g}" for k in FIGURES))
    return upright


# --search: the box of the broad search (log-uniform for the muscle figures, uniform for the
# CoM), wider than the fit's neighbourhood: a preload up to 60 mm puts the high-pressure
# muscle's equilibrium against its antagonist, preload / arm * (0.6 - 0.24) / (0.6 + 0.24),
# out to the 0.35 rad stop; a softer muscle keeps the hip spring's frequency
SEARCH_BOX = {"stiffness_per_mpa_n_m": (2e3, 2e4), "end_stiffness_n_m": (5e3, 1e6),
              "preload_m": (0.004, 0.06), "end_damping_n_s_m": (5.0, 1e4),
              "fill_time_constant_s": (0.05, 0.4), "com_forward_m": (-0.004, 0.008)}
SEARCH_CLEARANCE_M = 0.003     # a candidate clears the floor by this much at least (the knee as built)


def search_box(items: list[str]) -> dict[str, tuple[float, float]]:
    """SEARCH_BOX with the ranges of `--box NAME=LO:HI` items put in."""
    box = dict(SEARCH_BOX)
    for item in items:
        name, _, rng = item.partition("=")
        lo, _, hi = rng.partition(":")
        try:
            bounds = (float(lo), float(hi))
        except ValueError:
            bounds = (math.nan, math.nan)
        positive = name == "com_forward_m" or bounds[0] > 0.0
        if name not in box or not bounds[0] < bounds[1] or not positive:
            raise UserError(f"--box {item}: " + (f"no figure {name!r}" if name not in box
                                                  else "not a range LO:HI with LO < HI (LO > 0 for a muscle figure)"),
                            f"give --box NAME=LO:HI with NAME one of {', '.join(box)}, e.g. --box preload_m=0.005:0.02")
        box[name] = bounds
    return box


def latin_hypercube(box: dict[str, tuple[float, float]], samples: int, seed: int) -> list[dict[str, float]]:
    """`samples` points, each figure's range cut into that many strata with one point in each
    (log strata for the positive muscle figures, linear for the CoM)."""
    rng = np.random.default_rng(seed)
    points: list[dict[str, float]] = [{} for _ in range(samples)]
    for name, (lo, hi) in box.items():
        u = (rng.permutation(samples) + rng.uniform(size=samples)) / samples
        logs = name != "com_forward_m"
        a, b = (math.log(lo), math.log(hi)) if logs else (lo, hi)
        for point, v in zip(points, a + u * (b - a)):
            point[name] = float(math.exp(v) if logs else v)
    return points


def target_fractions(p: MaxParams, g: dict) -> dict[str, float]:
    """Each target of issue 23 item 2 as the walk's share of its tolerance (<= 1: met): Table
    IV's gait figures (|error| / tolerance), the body pitch over its 0.15 rad, the end state's
    rates over Table V's simulation tolerances, and 3 mm over the least clearance."""
    out = {}
    for figure in ("step_length_m", "step_frequency_hz", "speed_m_s", "interleg_at_heelstrike_rad",
                   "knee_extension_s"):
        ref, tolerance = reference_of(p, figure)
        out[figure] = abs(g[figure] - ref) / tolerance
    out["pitch_max_rad"] = g["pitch_max_rad"] / p.gait.body_pitch_max_rad
    for name in TABLE_V_SIM_FRACTION:
        out[name] = abs(g[name] - getattr(p.end_state_sim, name)) / end_state_tolerance(p, name)
    clearance_m = g["min_clearance_m"]
    out["min_clearance_m"] = SEARCH_CLEARANCE_M / clearance_m if clearance_m > 0.0 else math.inf
    return out


def misses(p: MaxParams, g: dict) -> list[str]:
    """The targets of item 2 (target_fractions) a walk misses; [] when it meets all."""
    if g.get("fell") or "step_length_m" not in g:
        return ["fell" if g.get("fell") else "too few steps"]
    return [name for name, share in target_fractions(p, g).items() if not share <= 1.0]


def worst_share(p: MaxParams, g: dict) -> float:
    """The largest share of its tolerance any target of item 2 takes (inf for a fall): a
    candidate with 0.8 meets every target with a fifth of each tolerance to spare."""
    if g.get("fell") or "step_length_m" not in g:
        return math.inf
    return max(target_fractions(p, g).values())


def search(p: MaxParams, samples: int, box: dict[str, tuple[float, float]], seed: int = 1,
           jobs: int = 2, out: Path | None = None, rank: str = "cost", basin_best: int = 0,
           holds: tuple[str, ...] = ("body",), log=print) -> list[tuple]:
    """A Latin hypercube of `samples` sets of the six figures, each a 20 s walk, ranked by the
    cost (with END_STATE_AT_TABLE_V and CLEARANCE_TARGET_M as set) or, rank "margin", by the
    worst share of a tolerance (worst_share); every candidate is written to `out` as a JSON
    line (its figures, its walk's, its cost, worst share and misses); the `basin_best` best
    walkers' basins (`basin`) are measured and logged."""
    import json

    from maxloop.sim.studies.executor import map_walks

    points = latin_hypercube(box, samples, seed)
    ranked = []
    sink = out.open("w", encoding="utf-8") if out else None
    try:
        for x, g in zip(points, map_walks(_walk_figures, [(p.source, x) for x in points], jobs)):
            q = with_figures(p, x)
            c, share, miss_list = cost(q, g), worst_share(q, g), misses(q, g)
            ranked.append((c, x, g, miss_list, share))
            if sink:
                sink.write(json.dumps({"cost": c, "worst_share": share, "figures": x, "walk": g,
                                       "misses": miss_list}) + "\n")
    finally:
        if sink:
            sink.close()
    ranked.sort(key=(lambda r: r[4]) if rank == "margin" else (lambda r: r[0]))
    walked = [r for r in ranked if r[0] < 200.0]
    meet = [r for r in ranked if not r[3]]
    log(f"{samples} candidates: {len(walked)} walked 20 s, {len(meet)} meet every target of item 2")
    best = [r for r in ranked if r[0] < 200.0][:basin_best]
    starts = basin(p, [x for _, x, _, _, _ in best], holds, jobs) if best else []
    for k, (c, x, g, miss_list, share) in enumerate(ranked[:max(10, basin_best)]):
        log(f"  cost {c:.2f}, worst share {share:.2f}: {_figures_line(g)}; "
            f"misses {', '.join(miss_list) or 'none'}"
            + (f"; {_basin_line(starts[k])}" if k < len(starts) else "") + "\n"
            f"    " + ", ".join(f"{name} {x[name]!r}" for name in x))
    return ranked


NO_CYCLE = "no cycle"              # basin's entry for a walker whose fixed point cannot be found


def basin(p: MaxParams, candidates: list[dict], holds: tuple[str, ...] = ("body",),
          jobs: int = 2) -> list[dict[str, list[dict]]]:
    """Item 2's robustness of each set of figures: the interleg-rate window of
    sim/studies/rate_window.py (starts at the walker's own fixed point on the end-state section,
    the interleg rate -2.0..0 rad/s, `holds` held, the deterministic walker), per hold its rows."""
    from maxloop.sim.studies.executor import map_walks

    return list(map_walks(_rate_window, [(p.source, x, holds) for x in candidates], jobs))


def doc_with_figures(source: str, x: dict[str, float]) -> dict:
    """The parameter document of `source` with the figures put in ([body] for com_forward_m,
    [muscle_fit] for the rest): what the studies' walks take."""
    from maxloop.core.config import read_toml
    from maxloop.sim.studies.sweep import apply_point

    doc, _ = apply_point(read_toml(Path(source)), {_dotted(k): v for k, v in x.items()})
    return doc


def _dotted(name: str) -> str:
    return ("body." if name == "com_forward_m" else "muscle_fit.") + name


def _rate_window(args: tuple) -> dict[str, list[dict]]:
    from maxloop.sim.studies.basin import fixed_point
    from maxloop.sim.studies.rate_window import rate_window

    source, x, holds = args
    doc = doc_with_figures(source, x)
    try:
        fixed = fixed_point(doc, source)
    except UserError as err:         # no cycle in 30 s (a candidate that walked 20 s can fall later)
        return {NO_CYCLE: [{"cause": err.cause}]}
    return {h: rate_window(doc, source, fixed, h) for h in holds}


def _basin_line(window: dict[str, list[dict]]) -> str:
    if NO_CYCLE in window:
        return f"no window: {window[NO_CYCLE][0]['cause']}"
    parts = []
    for hold, rows in window.items():
        walked = [f"{r['interleg_rate_rad_s']:+.2f}" for r in rows if r["outcome"] == "walks"]
        parts.append(f"{hold} rate held: {len(walked)} of {len(rows)} walk ({', '.join(walked) or 'none'})")
    return "; ".join(parts)


def _figures_line(g: dict) -> str:
    if "step_length_m" not in g:
        return f"fell or stopped after {g['steps']} steps"
    return (f"{g['step_length_m']:.3f} m, {g['step_frequency_hz']:.3f} Hz, {g['speed_m_s']:.3f} m/s, "
            f"interleg {g['interleg_at_heelstrike_rad']:.3f} rad, knee {g['knee_extension_s']:.3f} s, "
            f"pitch {g['pitch_max_rad']:.3f} rad, end state {g['interleg_rate_rad_s']:.3f} / "
            f"{g['body_rate_rad_s']:.3f} rad/s, clearance {1e3 * g['min_clearance_m']:.1f} mm, "
            f"leg to body {g['leg_to_body_max_rad']:.3f} rad")


def _walk_figures(args: tuple) -> dict:
    source, x = args                 # the parameter file's path: MaxParams does not pickle
    g = walk_firmware(with_figures(load_params(source), x), FIT_WALK_S)
    g.pop("summary", None)
    return g


# The joint fit of the five muscle figures and the body's fore-aft CoM (--fit --with-com, the
# firmware loop): every gait figure of the reference within its tolerance, 2.8 mm of clearance.
# The gait-only calibration (docs/plant.md, "Calibrated figures"); --write-com-variant.
COM_VARIANT = {"stiffness_per_mpa_n_m": 9270.2, "end_stiffness_n_m": 21540.0, "preload_m": 0.006128,
               "end_damping_n_s_m": 50.57, "fill_time_constant_s": 0.2081, "com_forward_m": 0.00258}
# The same figures refitted with the study's 5 mm of clearance as a target (Nelder-Mead from
# the default's figures, 160 walks, cost with --clearance 0.005: 0.28): 5.0 mm, every gait
# figure in its tolerance (docs/plant.md, "The foot"), with the ideal knee; --write-clearance-variant.
CLEARANCE_VARIANT = {"stiffness_per_mpa_n_m": 9128.0, "end_stiffness_n_m": 20409.0, "preload_m": 0.00794,
                     "end_damping_n_s_m": 57.74, "fill_time_constant_s": 0.1821, "com_forward_m": 0.00254}
# Refitted with the knee as built (the default's [knee]: play 0.05 rad, friction 0.02 N m,
# damping 0.005 N m s/rad), --fit --with-com --clearance 0.005 from the figures above (cost
# 8.92 -> 0.84 in 61 walks), rounded; the end stiffness and damping not determined, kept. The
# default's figures (docs/plant.md, "The knee as built, measured").
KNEE_AS_BUILT_VARIANT = {**CLEARANCE_VARIANT, "stiffness_per_mpa_n_m": 9962.0, "preload_m": 0.00744,
                         "fill_time_constant_s": 0.136, "com_forward_m": 0.00296}
# The knee as built with Table V's simulated end state (-0.610 / 1.040 rad/s) and Table IV's
# gait at 1.311 Hz: Levenberg-Marquardt (--fit --with-com --end-state-table-v --clearance 0.004)
# from the best of item 2's second search (docs/plant.md, "Item 2's search"). Not the default:
# it steps near the top of the frequency's tolerance and falls on 2 of 12 floors of +-1.0 mm
# where the default falls on none; --write-table-v-variant.
TABLE_V_VARIANT = {"stiffness_per_mpa_n_m": 9749.84, "end_stiffness_n_m": 704161.0, "preload_m": 0.00843887,
                   "end_damping_n_s_m": 2147.69, "fill_time_constant_s": 0.18406, "com_forward_m": 0.00399134}


def write_variant(src: Path, dst: Path, values: dict[str, float]) -> None:
    """Copy the parameter file with `values` put in place ([muscle_fit] for the muscle figures,
    [body] for com_forward_m), as `maxloop fit` writes its fitted.toml (host/fit_report.py)."""
    from maxloop.host.fit_report import with_values

    dotted = {_dotted(k): v for k, v in values.items()}
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(with_values(src.read_text(encoding="utf-8"), dotted), encoding="utf-8")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--walk", type=float, default=15.0, help="walk this long with the file's values")
    ap.add_argument("--launch", default="push")
    ap.add_argument("--fit", action="store_true", help="run the fit")
    ap.add_argument("--with-com", action="store_true", help="also fit the body's fore-aft CoM")
    ap.add_argument("--max-iterations", type=int, default=20, help="Levenberg-Marquardt iterations at most")
    ap.add_argument("--jobs", type=int, default=None, help="walks at once (default: one per core)")
    ap.add_argument("--params", default=None, help="the file to start from (default sim/config/max.toml)")
    ap.add_argument("--write-com-variant", metavar="PATH", default="",
                    help="write a copy of sim/config/max_published.toml with the gait-only calibration's figures")
    ap.add_argument("--write-clearance-variant", metavar="PATH", default="",
                    help="write a copy of sim/config/max_published.toml with the clearance refit's (the default's) figures")
    ap.add_argument("--write-table-v-variant", metavar="PATH", default="",
                    help="write a copy of sim/config/max.toml (the knee as built) with Table V's end-state variant")
    ap.add_argument("--clearance", type=float, default=0.0, metavar="M",
                    help="also aim at this least swing-foot clearance, m (e.g. 0.005: the study's 5 mm)")
    ap.add_argument("--fastest", type=int, default=0, metavar="N",
                    help="N random samples of the five figures: the fastest walkers found")
    ap.add_argument("--end-state-table-v", action="store_true",
                    help="weigh the end state's rates at Table V's simulation tolerances (15 %%, 10 %%)")
    ap.add_argument("--search", type=int, default=0, metavar="N",
                    help="N Latin-hypercube sets of the five figures and the CoM in SEARCH_BOX")
    ap.add_argument("--box", action="append", default=[], metavar="NAME=LO:HI",
                    help="with --search: another range for one figure (repeatable)")
    ap.add_argument("--seed", type=int, default=1, help="with --search: the sampling seed")
    ap.add_argument("--out", default="", metavar="PATH", help="with --search: every candidate as JSON lines")
    ap.add_argument("--rank", choices=("cost", "margin"), default="cost",
                    help="with --search: best by the cost, or by the worst share of a tolerance")
    ap.add_argument("--basin", type=int, default=0, metavar="K",
                    help="item 2's interleg-rate window (sim/studies/rate_window.py): of the file "
                         "(any K), or with --search of its K best")
    ap.add_argument("--hold", default="body", metavar="STATES",
                    help="with --basin: the states held, comma-separated of body, stance, swing")
    ap.add_argument("--write-best", default="", metavar="PATH",
                    help="with --search: a copy of --params with the best candidate's six figures")
    args = ap.parse_args()
    from maxloop.sim.studies.rate_window import HOLDS

    holds = tuple(args.hold.split(","))
    if any(h not in HOLDS for h in holds):
        raise UserError(f"--hold {args.hold}: no such state", f"hold one of {', '.join(HOLDS)}, comma-separated")
    global CLEARANCE_TARGET_M, END_STATE_AT_TABLE_V
    CLEARANCE_TARGET_M = args.clearance
    END_STATE_AT_TABLE_V = args.end_state_table_v
    for path, values in ((args.write_com_variant, COM_VARIANT),
                         (args.write_clearance_variant, CLEARANCE_VARIANT)):
        if path:
            from maxloop.core.config import CONFIG_DIR

            # the study's published file with a variant's six figures
            write_variant(CONFIG_DIR / "max_published.toml", Path(path), values)
            load_params(path)                         # it must still load and check
            print(f"wrote {path}: {values}")
            return 0
    if args.write_table_v_variant:
        from maxloop.core.config import DEFAULT_PARAMS_PATH

        from maxloop.host.fit_report import marked_calibrated

        dst = Path(args.write_table_v_variant)
        write_variant(DEFAULT_PARAMS_PATH, dst, TABLE_V_VARIANT)
        dst.write_text(marked_calibrated(dst.read_text(encoding="utf-8"),
                                         {_dotted(k): v for k, v in TABLE_V_VARIANT.items()},
                                         "tools/fit_muscles.py TABLE_V_VARIANT: the knee as built, fitted to the "
                                         "study's gait and Table V's simulated end state (docs/plant.md, "
                                         "\"Item 2's search\")"), encoding="utf-8")
        load_params(args.write_table_v_variant)
        print(f"wrote {args.write_table_v_variant}: {TABLE_V_VARIANT}")
        return 0
    p = load_params(args.params)
    if args.fastest:
        fastest(p, args.fastest, log=lambda m: print(m, flush=True))
        return 0
    if args.search:
        box = search_box(args.box)
        ranked = search(p, args.search, box, args.seed, args.jobs or 2,
                        Path(args.out) if args.out else None, args.rank, args.basin, holds,
                        log=lambda m: print(m, flush=True))
        if args.write_best and ranked[0][0] < 200.0:
            write_variant(Path(p.source), Path(args.write_best), ranked[0][1])
            load_params(args.write_best)
            print(f"wrote {args.write_best}")
        return 0
    if args.fit:
        names = FIGURES + (("com_forward_m",) if args.with_com else ())
        fit(p, names, args.max_iterations, args.jobs, log=lambda m: print(m, flush=True))
        return 0
    g = walk_firmware(p, args.walk, args.launch)
    g.pop("summary", None)
    print(g)
    if "step_length_m" in g:
        print("cost", round(cost(p, g, args.walk), 2), "misses", misses(p, g))
        if args.basin:
            window = basin(p, [{}], holds, 1)[0]
            for hold, rows in ({} if NO_CYCLE in window else window).items():
                print(f"{hold} rate held: " + ", ".join(f"{r['interleg_rate_rad_s']:+.2f} {r['outcome']}"
                                                         for r in rows))
            if NO_CYCLE in window:
                print(_basin_line(window))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except UserError as err:                 # a bad option or parameter file: one message
        print(f"fit_muscles: {err.cause}\n  fix: {err.fix}", file=sys.stderr)
        sys.exit(2)
