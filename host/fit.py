"""Fit named parameters of the model to a recorded walk (`maxloop fit`, docs/fit.md).

The log's per-step figures (host/step_figures.py) are the data. The model is the real closed
loop (sim/loop/cosim.py with the firmware library) of the parameter file with candidate
values; each candidate walks as far as the log did, its telemetry is decoded and measured by
the same code as the log's, and the residual of every figure is

    (model mean - log mean) / log standard error

over the steps on each stance leg. sim/studies/least_squares.py fits them (Levenberg-
Marquardt, central-difference Jacobian); the walks of each batch run at once on the studies'
executor (sim/studies/executor.py).
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from maxloop.core.errors import UserError
from maxloop.host.fit_identify import Identifiability, identify
from maxloop.host.step_figures import SCALARS, STANCES, TRACES, StepFigures, step_figures

# The candidates of the default fitted set, of which `maxloop fit` fits those the log's figures
# determine (host/fit_screen.py): the five uncertain muscle figures and the body's fore-aft
# CoM (docs/plant.md, "Muscle fit").
DEFAULT_CANDIDATES = ("muscle_fit.stiffness_per_mpa_n_m", "muscle_fit.end_stiffness_n_m",
                      "muscle_fit.preload_m", "muscle_fit.end_damping_n_s_m",
                      "muscle_fit.fill_time_constant_s", "body.com_forward_m")
# The finite-difference step (one unit of the fit's scaled coordinates): 3 % of the start
# value, large enough that a walk's figures move by several standard errors (smaller steps
# meet the telemetry's 20 ms and one-count resolution); the CoM, whose start may be 0, 0.5 mm.
RELATIVE_STEP = 0.03
DEFAULT_STEPS = {"body.com_forward_m": 0.0005}
MIN_STEPS_PER_STANCE = 3
# The model's figures of a point are the mean over AVERAGE_WALKS walks: at the point and at
# AVERAGE_WALKS - 1 points JITTER_Z units of z around it (fixed, seeded directions). A walk's
# figures are a rough function of its parameters: the 1 ms physics step and firmware tick make
# heel strikes jump, so a change of 3e-6 of the stiffness raises the cost at the truth from
# 0.3 to 98 over 128 residuals, and single walks 0.01 units apart scatter by about a standard
# error per figure, independently. The mean of K such walks scatters sqrt(K) less, which is
# what the central differences and the probes of the model's noise then see (docs/fit.md,
# "A smooth objective"). The jitter itself (0.03 % of a 3 % step) is far below any s.d.
AVERAGE_WALKS = 4
JITTER_Z = 0.01
JITTER_SEED = 23
SPEC_FIX = ("give --fit SECTION.KEY or SECTION.KEY:STEP, a number of the parameter file "
            "(e.g. --fit muscle_fit.preload_m --fit body.com_forward_m:0.0005; docs/fit.md)")


@dataclass(frozen=True)
class FitParameter:
    name: str         # dotted: section.key (section.sub.key)
    start: float      # its value in the parameter file
    step: float       # the finite-difference step, one unit of z

    def value(self, z: float) -> float:
        return self.start + z * self.step


def parse_parameter(spec: str, doc: Mapping[str, Any]) -> FitParameter:
    """`NAME` or `NAME:STEP`, NAME a float of the parameter document."""
    name, colon, step_text = spec.strip().partition(":")
    name = name.strip()
    if not name or "." not in name:
        raise UserError(f"--fit {spec!r} is not a parameter of the file", SPEC_FIX)
    start = number_of(doc, name)
    if colon:
        try:
            step = float(step_text)
        except ValueError:
            raise UserError(f"--fit {spec!r}: the step {step_text!r} is not a number", SPEC_FIX) from None
        if not (math.isfinite(step) and step > 0):
            raise UserError(f"--fit {spec!r}: the step must be a positive number", SPEC_FIX)
    elif name in DEFAULT_STEPS:
        step = DEFAULT_STEPS[name]
    elif start != 0.0:
        step = RELATIVE_STEP * abs(start)
    else:
        raise UserError(f"--fit {name}: its start value is 0, so it has no relative step",
                        f"give the step with the name, --fit {name}:STEP (in the unit of the value)")
    return FitParameter(name, start, step)


def number_of(doc: Mapping[str, Any], name: str) -> float:
    """The float at dotted `name` in the document; a UserError naming what is wrong."""
    *path, key = name.split(".")
    table: Any = doc
    for depth, part in enumerate(path):
        if not isinstance(table, Mapping) or not isinstance(table.get(part), Mapping):
            section = ".".join(path[:depth + 1])
            known = sorted(k for k, v in (table.items() if isinstance(table, Mapping) else ())
                           if isinstance(v, Mapping))
            near = difflib.get_close_matches(part, known, n=1)
            raise UserError(f"--fit {name}: the parameter file has no section [{section}]"
                            + (f"; did you mean [{'.'.join(path[:depth] + [near[0]])}]?" if near else ""),
                            "name a section of sim/config/max.toml (docs/plant.md, docs/sim.md)")
        table = table[part]
    section = ".".join(path)
    numbers = sorted(k for k, v in table.items()
                     if isinstance(v, (int, float)) and not isinstance(v, bool))
    if key not in table:
        near = difflib.get_close_matches(key, numbers, n=1)
        raise UserError(f"--fit {name}: [{section}] has no key {key!r}"
                        + (f"; did you mean {near[0]!r}?" if near else ""),
                        f"numbers in [{section}]: {', '.join(numbers) or 'none'}")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UserError(f"--fit {name}: [{section}] {key} = {value!r} is not a number",
                        f"fit a number; the numbers in [{section}]: {', '.join(numbers) or 'none'}")
    if isinstance(value, int):
        raise UserError(f"--fit {name}: [{section}] {key} = {value} is a whole number (a count or "
                        "a setting), which a least-squares fit cannot vary by fractions",
                        "fit a real-valued parameter, or sweep this one (maxloop sweep --set)")
    return float(value)


def check_unique(parameters: Sequence[FitParameter]) -> None:
    names = [p.name for p in parameters]
    if len(set(names)) != len(names):
        raise UserError(f"a parameter is fitted twice: {names}", "give each --fit once")


# ---- the log -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Log:
    directory: Path
    kind: str                    # "simulation run" | "recording"
    figures: StepFigures
    steps_total: int             # steps seen (launch and dropped ones included)


def read_log(directory: Path, doc: Mapping[str, Any], source: str, skip_steps: int) -> Log:
    """The log's step figures; its units from the parameter document (a simulation run's
    encoder zeros from its run.json, as `maxloop replay` reads it)."""
    from maxloop.host.replay import load_recording
    from maxloop.host.sim_truth import load_truth
    from maxloop.host.units import units_from_dict

    directory = Path(directory)
    if not directory.is_dir():
        raise UserError(f"{directory} is not a directory",
                        "give a recording directory (maxloop log --out) or a run directory of "
                        "maxloop sim (runs/<time>/)")
    traces, _ = load_recording(directory)
    truth = load_truth(directory)
    units = units_from_dict(dict(doc), source)
    if truth is not None:
        units = truth.units(units)
    gm = doc.get("gait_metrics", {})
    figs = step_figures(traces, units, gm["knee_flexed_rad"], gm["knee_extended_rad"], skip_steps)
    total = figs.skipped_steps + figs.dropped_steps + figs.steps
    short = [leg for leg in STANCES if figs.steps_on(leg) < MIN_STEPS_PER_STANCE]
    if short:
        raise UserError(
            f"{directory}: {figs.steps} step(s) after the first {figs.skipped_steps} (the launch, "
            f"--skip-steps) and {figs.dropped_steps} dropped for lost frames; a fit needs at least "
            f"{MIN_STEPS_PER_STANCE} on each stance leg ({', '.join(f'{leg} {figs.steps_on(leg)}' for leg in STANCES)})",
            f"record a longer walk (about {2 * MIN_STEPS_PER_STANCE + skip_steps + 1} steps or more), "
            "or give a smaller --skip-steps")
    return Log(directory, "simulation run" if truth is not None else "recording", figs, total)


# ---- the model's walks ---------------------------------------------------------------------
@dataclass(frozen=True)
class ModelWalk:
    """One candidate's walk, picklable for the executor's workers."""

    doc: Mapping[str, Any]
    source: str
    point: Mapping[str, float]          # dotted name -> value
    seed: int
    launch: str
    max_time_s: float
    max_steps: int
    skip_steps: int
    steps: int                          # figures over this many steps after the skipped ones
    firmware_lib: str | None = None


def walk_model(spec: ModelWalk) -> tuple[StepFigures | None, str]:
    """(the walk's step figures, "") or (None, why not: out of range, fell, stopped)."""
    from maxloop.host.replay import traces_from_frames
    from maxloop.host.sim_truth import SimTruth
    from maxloop.host.telemetry import decode_all
    from maxloop.host.units import units_from_dict
    from maxloop.sim.loop.spread import without_spread
    from maxloop.sim.studies.sweep import apply_point, cosim_at

    try:
        # the model is the deterministic walker: the robot's spread would put noise into every
        # finite difference; the log's own scatter is the data's uncertainty (docs/fit.md)
        cosim = cosim_at(without_spread(spec.doc), spec.source, spec.point, spec.firmware_lib,
                         seed=spec.seed, launch=spec.launch)
    except UserError as err:
        return None, f"not a valid parameter set: {err.cause}"
    run = cosim.run(max_time_s=spec.max_time_s, max_steps=spec.max_steps)
    frames, _ = decode_all(run.uart)
    if not frames:
        return None, "no telemetry"
    changed, _ = apply_point(spec.doc, spec.point)
    units = SimTruth({}, run.meta).units(units_from_dict(changed, spec.source))
    gm = spec.doc["gait_metrics"]
    figs = step_figures(traces_from_frames(frames), units, gm["knee_flexed_rad"],
                        gm["knee_extended_rad"], spec.skip_steps, spec.steps)
    if figs.steps < spec.steps:
        how = f"fell ({run.gait.fall.kind})" if run.gait.fell else "stopped" \
            if run.gait.stopped_s is not None else "walked too slowly"
        return None, f"{how} after {figs.steps} of the log's {spec.steps} steps"
    return figs, ""


# ---- residuals -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Comparison:
    """The log's figures as one vector, and the model's compared with them."""

    keys: tuple[str, ...]                       # figure.stance, those the log has
    slices: Mapping[str, slice]
    mean: np.ndarray
    error: np.ndarray
    covariance: np.ndarray                      # of the means, in standard errors (1 on the diagonal)

    @classmethod
    def of(cls, figs: StepFigures) -> "Comparison":
        summary = figs.summary()
        keys, means, errors, slices, at = [], [], [], {}, 0
        for name in SCALARS + TRACES:
            for leg in STANCES:
                key = f"{name}.{leg}"
                m, e = (np.atleast_1d(a) for a in summary[key])
                if not (np.all(np.isfinite(m)) and np.all(np.isfinite(e)) and np.all(e > 0)):
                    continue          # e.g. a knee that never re-extends in the log
                keys.append(key)
                means.append(m)
                errors.append(e)
                slices[key] = slice(at, at + len(m))
                at += len(m)
        mean, error = np.concatenate(means), np.concatenate(errors)
        return cls(tuple(keys), slices, mean, error, _covariance_of_means(figs, keys, slices, error))

    def model_vector(self, figs: StepFigures) -> np.ndarray:
        summary = figs.summary()
        return np.concatenate([np.atleast_1d(summary[k][0]) for k in self.keys])

    def residuals(self, figs: StepFigures | None) -> np.ndarray | None:
        if figs is None:
            return None
        r = (self.model_vector(figs) - self.mean) / self.error
        return r if np.all(np.isfinite(r)) else None


def _covariance_of_means(figs: StepFigures, keys: Sequence[str], slices: Mapping[str, slice],
                         error: np.ndarray) -> np.ndarray:
    """The covariance of the log's mean figures from its steps (a step's figures and a trace's
    points vary together), each stance leg's steps apart (the two legs' means are taken over
    different steps), in standard errors: the sample covariance over n, with the
    quantisation floor of `mean_and_error` on the diagonal."""
    m = len(error)
    cov = np.zeros((m, m))
    on = np.array(figs.stance)
    for leg in STANCES:
        mine = [k for k in keys if k.endswith("." + leg)]
        if not mine:
            continue
        sel = on == leg
        cols, idx, floor = [], [], []
        for key in mine:
            name = key.rsplit(".", 1)[0]
            values = figs.scalars[name] if name in figs.scalars else figs.traces[name]
            v = np.asarray(values[sel], dtype=float).reshape(int(sel.sum()), -1)
            v = np.where(np.isfinite(v), v, np.nanmean(v, axis=0))   # a missing value: no deviation
            cols.append(v)
            idx.extend(range(slices[key].start, slices[key].stop))
            floor.extend([figs.resolution[name] ** 2 / 12.0] * v.shape[1])
        V = np.hstack(cols)
        n = len(V)
        S = (np.cov(V, rowvar=False, ddof=1).reshape(len(idx), len(idx)) + np.diag(floor)) / n
        cov[np.ix_(idx, idx)] = S
    return cov / np.outer(error, error)


# ---- the fit -------------------------------------------------------------------------------
@dataclass
class FitResult:
    parameters: tuple[FitParameter, ...]
    values: np.ndarray
    sd: np.ndarray
    covariance: np.ndarray
    comparison: Comparison
    log: Log
    start_figures: StepFigures                  # the walk at the start point itself (plots)
    fitted_figures: StepFigures                 # the walk at the fitted point itself
    start_vector: np.ndarray                    # the model's figures at the start, averaged
    fitted_vector: np.ndarray                   # ... and at the fitted point
    lsq: Any                                    # sim.studies.least_squares.LeastSquaresResult
    identifiability: Identifiability
    walks: int
    wall_s: float
    settings: dict

    @property
    def correlation(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.covariance / np.outer(self.sd, self.sd)

    def residuals_by_figure(self) -> dict[str, dict]:
        """Per figure: the log's mean and standard error, the start and fitted model's mean,
        the residuals in standard errors and their sum of squares."""
        c = self.comparison
        start, fitted = self.start_vector, self.fitted_vector
        out = {}
        for key in c.keys:
            s = c.slices[key]
            r_start = (start[s] - c.mean[s]) / c.error[s]
            r_fit = (fitted[s] - c.mean[s]) / c.error[s]
            scalar = s.stop - s.start == 1
            out[key] = {
                "log": _num(c.mean[s], scalar), "log_se": _num(c.error[s], scalar),
                "start_model": _num(start[s], scalar), "fitted_model": _num(fitted[s], scalar),
                "residual_start": _num(r_start, scalar), "residual": _num(r_fit, scalar),
                "sum_sq_start": float(r_start @ r_start), "sum_sq": float(r_fit @ r_fit),
                "points": s.stop - s.start,
            }
        return out


def _num(a: np.ndarray, scalar: bool) -> Any:
    return float(a[0]) if scalar else [float(v) for v in a]


class Fitter:
    """The log, the parameters and the walk settings; `run()` fits."""

    def __init__(self, log: Log, doc: Mapping[str, Any], source: str,
                 parameters: Sequence[FitParameter], *, seed: int = 0, launch: str = "push",
                 firmware_lib: str | None = None, average: int = AVERAGE_WALKS) -> None:
        check_unique(parameters)
        self.log, self.doc, self.source = log, doc, source
        self.parameters = tuple(parameters)
        self.comparison = Comparison.of(log.figures)
        if len(self.comparison.mean) <= len(self.parameters):
            raise UserError(f"{len(self.comparison.mean)} figures cannot determine "
                            f"{len(self.parameters)} parameters", "fit fewer parameters")
        self.seed, self.launch, self.firmware_lib = seed, launch, firmware_lib
        if average < 1:
            raise UserError(f"--average {average} is not a count of walks", "give 1 or more")
        self.jitter = jitter_offsets(len(self.parameters), average)
        self._cache: dict[tuple, tuple[StepFigures | None, str]] = {}
        self.walks = 0
        from maxloop.sim.studies.sweep import check_points
        check_points(doc, [self.point(np.zeros(len(parameters)))], source)   # the start loads

    def point(self, z: np.ndarray) -> dict[str, float]:
        return {p.name: p.value(float(v)) for p, v in zip(self.parameters, z)}

    def spec(self, z: np.ndarray) -> ModelWalk:
        f = self.log.figures
        max_steps = f.skipped_steps + f.dropped_steps + f.steps + 3
        # room for a model walking at half the log's step frequency, and its launch
        period_s = float(np.mean(f.scalars["period_s"]))
        return ModelWalk(
            doc=self.doc, source=self.source, point=self.point(z), seed=self.seed,
            launch=self.launch, max_time_s=2.0 * max_steps * period_s + 5.0, max_steps=max_steps, skip_steps=f.skipped_steps, steps=f.steps,
            firmware_lib=self.firmware_lib)

    def run(self, executor: Any, progress: Callable[[str, int, int], None] | None = None,
            max_iterations: int = 20, log: Callable[[Any], None] | None = None) -> FitResult:
        """Fit on `executor` (sim.studies.executor.Executor, entered). `progress(what, done,
        total)` after every walk of a batch."""
        import time

        from maxloop.sim.studies.least_squares import levenberg_marquardt

        wall0 = time.perf_counter()

        def evaluate(points: Sequence[np.ndarray], what: str) -> list:
            return self.evaluate(executor, points, what, progress)

        lsq = levenberg_marquardt(evaluate, len(self.parameters), max_iterations=max_iterations,
                                  data_covariance=self.comparison.covariance,
                                  realisations=self.single_residuals, log=log)
        ident = identify(lsq.covariance_z, lsq.z, lsq.residuals, lsq.jacobian,
                         lambda points: evaluate(points, "profile"))
        steps = np.array([p.step for p in self.parameters])
        values = np.array([p.value(v) for p, v in zip(self.parameters, lsq.z)])
        cov = lsq.covariance_z * np.outer(steps, steps)
        z0 = np.zeros(len(steps))
        start, fitted = self._cache[_key(z0)][0], self._cache[_key(lsq.z)][0]
        start_vector, fitted_vector = self.model_vector_at(z0), self.model_vector_at(lsq.z)
        assert start is not None and fitted is not None
        assert start_vector is not None and fitted_vector is not None
        return FitResult(
            parameters=self.parameters, values=values, sd=np.sqrt(np.abs(np.diag(cov))),
            covariance=cov, comparison=self.comparison, log=self.log, start_figures=start,
            fitted_figures=fitted, start_vector=start_vector, fitted_vector=fitted_vector, lsq=lsq, identifiability=ident,
            walks=self.walks, wall_s=time.perf_counter() - wall0,
            settings={"params": self.source, "seed": self.seed, "launch": self.launch,
                      "skip_steps": self.log.figures.skipped_steps, "steps": self.log.figures.steps,
                      "max_iterations": max_iterations, "average_walks": len(self.jitter)})

    def evaluate(self, executor: Any, points: Sequence[np.ndarray], what: str,
                 progress: Callable[[str, int, int], None] | None = None) -> list:
        """The residual vectors at `points` (None where a walk cannot be compared), the walks
        not yet in the cache run at once on `executor`; `what` names the batch for `progress`."""
        walks = {_key(z + d): z + d for z in points for d in self.jitter}
        todo = [(k, w) for k, w in walks.items() if k not in self._cache]
        specs = [self.spec(w) for _, w in todo]

        def tick(done: int, total: int) -> None:
            if progress:
                progress(what, done, total)
        for (k, _), res in zip(todo, executor.map(walk_model, specs, tick)):
            self._cache[k] = res
        self.walks += len(todo)
        return [self.residuals_at(z) for z in points]

    def model_vector_at(self, z: np.ndarray) -> np.ndarray | None:
        """The model's figures at z: the mean over the walks at z + each jitter offset (None if
        one of them could not be compared: it fell or stopped)."""
        vectors = []
        for d in self.jitter:
            figs = self._cache[_key(z + d)][0]
            if figs is None:
                return None
            vectors.append(self.comparison.model_vector(figs))
        return np.mean(vectors, axis=0)

    def single_residuals(self, points: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The residuals of each single walk behind the (walked) points' averages: one walk's
        scatter, what the log, itself one walk, carries (least_squares.py, S_real)."""
        c = self.comparison
        out = []
        for z in points:
            for d in self.jitter:
                figs = self._cache[_key(z + d)][0]
                if figs is not None:
                    r = (c.model_vector(figs) - c.mean) / c.error
                    if np.all(np.isfinite(r)):
                        out.append(r)
        return out

    def residuals_at(self, z: np.ndarray) -> np.ndarray | None:
        v = self.model_vector_at(z)
        if v is None:
            return None
        r = (v - self.comparison.mean) / self.comparison.error
        return r if np.all(np.isfinite(r)) else None


def _key(z: np.ndarray) -> tuple:
    return tuple(np.round(z, 12))


def jitter_offsets(p: int, k: int) -> list[np.ndarray]:
    """The point itself and k - 1 offsets of JITTER_Z units in fixed random directions."""
    rng = np.random.default_rng(JITTER_SEED)
    out = [np.zeros(p)]
    for _ in range(k - 1):
        u = rng.normal(size=p)
        out.append(JITTER_Z * u / math.sqrt(math.fsum((u * u).tolist())))
    return out
