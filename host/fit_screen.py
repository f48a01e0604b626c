"""The default fitted set: of the candidate parameters, those a log's figures determine
(`maxloop fit` without --fit; docs/fit.md, "The default fitted set").

At the start point and with every candidate, the walks a fit begins with (the start, its
central-difference Jacobian, the noise probes around it: host/fit.py, sim/studies/
least_squares.py) give each candidate's s.d. and inflation (host/fit_identify.py). A candidate
is kept when its s.d. is under one finite-difference step (the verdict `determined`) and its
inflation at most MAX_INFLATION (its correlation with the others costs at most that factor:
a pair correlated up to 0.87). While one fails, the failing candidate with the largest s.d.
is left out and the rest are judged again, from the same walks (the Jacobian's other columns).
Six candidates cost K (1 + 2 * 6 + 12) walks at --average K: 100 at the default 4.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from maxloop.core.errors import UserError
from maxloop.host.fit_identify import DETERMINED_SD_STEPS, conditional_sd

MAX_INFLATION = 2.0


@dataclass(frozen=True)
class ScreenRound:
    indices: tuple[int, ...]            # the candidates judged in this round
    sd_steps: tuple[float, ...]         # theirs, in units of each one's step
    inflation: tuple[float, ...]
    left_out: int | None                # the candidate left out after it (None: all kept)


@dataclass(frozen=True)
class Screening:
    names: tuple[str, ...]              # the candidates
    rounds: tuple[ScreenRound, ...]
    walks: int

    @property
    def kept(self) -> tuple[int, ...]:
        return self.rounds[-1].indices

    def why_left_out(self, i: int) -> str:
        """'' for a kept candidate; else the round's figures that left it out."""
        for rnd in self.rounds:
            if rnd.left_out == i:
                at = rnd.indices.index(i)
                if not math.isfinite(rnd.sd_steps[at]):
                    return "the figures do not see it (no change, or one in proportion to another's)"
                return (f"s.d. {rnd.sd_steps[at]:.3g} steps, inflation {rnd.inflation[at]:.2f} "
                        f"beside {len(rnd.indices) - 1} other(s)")
        return ""


def fails(sd_steps: float, inflation: float) -> bool:
    return not (sd_steps < DETERMINED_SD_STEPS and inflation <= MAX_INFLATION)


def choose(jacobian: np.ndarray, probe_residuals: Sequence[np.ndarray],
           single_residuals: Sequence[np.ndarray], data_covariance: np.ndarray) -> tuple[ScreenRound, ...]:
    """The rounds of the module text, from the start's Jacobian (all candidates' columns) and
    its noise probes' residuals."""
    from maxloop.sim.studies.least_squares import noise_covariance

    idx = list(range(jacobian.shape[1]))
    rounds = []
    while True:
        # the noises alone: at the start the probes' cost is the distance to the fit's minimum
        cov, _, _ = noise_covariance(jacobian[:, idx], probe_residuals, data_covariance,
                                     single_residuals, misfit=False)
        sd = np.sqrt(np.abs(np.diag(cov)))
        infl = sd / conditional_sd(cov, sd)
        bad = [k for k in range(len(idx)) if fails(float(sd[k]), float(infl[k]))]
        if not bad or len(idx) == 1:
            rounds.append(ScreenRound(tuple(idx), tuple(map(float, sd)), tuple(map(float, infl)), None))
            if bad:
                raise UserError("the log's figures determine none of the candidate parameters at the "
                                f"start (the last, s.d. {float(sd[0]):.3g} steps)",
                                "name the parameters to fit with --fit, or record a longer walk")
            return tuple(rounds)
        worst = max(bad, key=lambda k: np.nan_to_num(sd[k], nan=np.inf))
        rounds.append(ScreenRound(tuple(idx), tuple(map(float, sd)), tuple(map(float, infl)), idx[worst]))
        idx.pop(worst)


def screen(fitter: Any, executor: Any,
           progress: Callable[[str, int, int], None] | None = None) -> Screening:
    """Screen `fitter`'s parameters (host.fit.Fitter over every candidate) on `executor`."""
    from maxloop.sim.studies.least_squares import jacobian, probe_points

    p = len(fitter.parameters)
    z0 = np.zeros(p)

    def evaluate(points: Sequence[np.ndarray], _what: str = "") -> list:
        return fitter.evaluate(executor, points, "screen", progress)      # one name for them all

    (r0,) = evaluate([z0])
    if r0 is None:
        raise UserError("the model cannot be evaluated at the start (it falls or stops before "
                        "the log's steps are done)",
                        "start from a parameter file whose walker walks as long as the log "
                        "(--params), or fit a shorter log")
    J, _, _ = jacobian(evaluate, z0, r0)
    probes = probe_points(z0)
    good = [(q, r) for q, r in zip(probes, evaluate(probes)) if r is not None]
    if len(good) < 2:
        raise UserError("the model cannot be walked beside the start (it falls or stops)",
                        "name the parameters to fit with --fit, or start from another --params")
    rounds = choose(J, [r for _, r in good], fitter.single_residuals([q for q, _ in good]),
                    fitter.comparison.covariance)
    return Screening(tuple(q.name for q in fitter.parameters), rounds, fitter.walks)
