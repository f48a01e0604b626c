"""`maxloop fit`: the log's step figures, the least-squares fit, the recovery of known
parameters from a simulated log, and bad input."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from maxloop.core.config import DEFAULT_PARAMS_PATH, read_toml
from maxloop.host.cli import main

STIFFNESS = "muscle_fit.stiffness_per_mpa_n_m"
COM = "body.com_forward_m"
LOG_SECONDS = "25"          # about 29 steps: 6 launch steps left out, the rest fitted
SKIP_STEPS = 6


@pytest.fixture(scope="module")
def perturbed_log(tmp_path_factory):
    """A simulated log of Max with stiffness -5 % and the body CoM 1.5 mm further forward
    than the default file, sensor-noise seed 1 (the fit's model walks with seed 0). Not -10 %
    as before the knee as built: with the latch's play that robot (and the -8 % one) falls at
    its launch, its first swing knee, starting from rest, still within the play when the 60 ms
    release pulse ends, caught again and straight (docs/fit.md, "Recovery")."""
    from maxloop.host.fit_report import with_values

    doc = read_toml(DEFAULT_PARAMS_PATH)
    truth = {STIFFNESS: 0.95 * doc["muscle_fit"]["stiffness_per_mpa_n_m"],
             COM: doc["body"]["com_forward_m"] + 0.0015}
    d = tmp_path_factory.mktemp("fitlog")
    params = d / "perturbed.toml"
    params.write_text(with_values(DEFAULT_PARAMS_PATH.read_text(), truth))
    # without the robot's spread: the tolerances below are those of the model's own noise. With
    # it (the default) the log scatters more and the fit says so: measured CoM 3.89 +- 0.12 mm
    # (truth 4.08), strikes seen up to 28 ms late (the 3 ms switch bounce); docs/fit.md.
    assert main(["sim", "--params", str(params), "--seconds", LOG_SECONDS, "--seed", "1",
                 "--no-spread", "--no-plots", "--out", str(d / "log")]) == 0
    return d / "log", truth


# ---- the figures from telemetry --------------------------------------------------------------
@pytest.mark.slow
def test_the_telemetry_figures_agree_with_the_plants_truth(perturbed_log):
    """Heel strikes and figures read from the frames alone match sim/loop/gait.py's from the
    plant's truth: a strike seen at the first frame after it (within a frame, 20 ms, and the
    switch's debounce), periods and knee times (timed from that frame) within the same, the
    interleg angle within what the joint moves in the last frame before the strike."""
    from maxloop.host.fit import read_log

    log_dir, _ = perturbed_log
    doc = read_toml(log_dir / "params.toml")
    figs = read_log(log_dir, doc, str(log_dir / "params.toml"), skip_steps=SKIP_STEPS).figures
    truth_steps = list(csv.DictReader((log_dir / "steps.csv").open()))[SKIP_STEPS:SKIP_STEPS + figs.steps]
    assert figs.steps >= 12 and len(truth_steps) == figs.steps
    for k, st in enumerate(truth_steps):
        assert 0.0 <= figs.start_s[k] - float(st["start_s"]) <= 0.025
        assert abs(figs.scalars["period_s"][k] - float(st["duration_s"])) <= 0.025
        assert figs.stance[k] != st["swing_foot"]
        assert abs(figs.scalars["interleg_at_heelstrike_rad"][k] - float(st["end_interleg_rad"])) \
            <= 0.02 * abs(float(st["end_interleg_rate_rad_s"])) + 0.004
        assert abs(figs.scalars["knee_extension_s"][k] - float(st["knee_extension_s"])) <= 0.025
    assert set(figs.stance) == {"inner", "outer"}


def test_a_figures_standard_error_has_the_records_resolution_as_a_floor():
    from maxloop.host.step_figures import mean_and_error

    m, e = mean_and_error(np.array([0.94, 0.94, 0.94, 0.94]), 0.02)
    assert m == pytest.approx(0.94) and e == pytest.approx(0.02 / math.sqrt(12) / 2)
    m, e = mean_and_error(np.array([1.0, 3.0, np.nan]), 0.0)
    assert m == pytest.approx(2.0) and e == pytest.approx(math.sqrt(2.0) / math.sqrt(2))
    _, e = mean_and_error(np.array([1.0]), 0.1)
    assert math.isnan(e)


# ---- the least-squares fit -------------------------------------------------------------------
def test_levenberg_marquardt_recovers_a_line_with_the_textbook_uncertainty():
    """Residuals of unit variance, a model without jitter: the fit is the linear least-squares
    one and its covariance (J'J)^-1 (the probes see no model noise, c = 1)."""
    from maxloop.sim.studies.least_squares import levenberg_marquardt

    rng = np.random.default_rng(5)
    x = np.linspace(0, 1, 40)
    true = np.array([2.0, -1.0])
    y = true[0] * x + true[1] + rng.normal(size=x.size)
    start, step = np.array([0.0, 0.0]), np.array([0.5, 0.5])

    def evaluate(points, what):
        return [(start[0] + z[0] * step[0]) * x + (start[1] + z[1] * step[1]) - y for z in points]

    res = levenberg_marquardt(evaluate, 2)
    X = np.column_stack([x, np.ones_like(x)])
    ols = np.linalg.lstsq(X, y, rcond=None)[0]
    fitted = start + res.z * step
    assert fitted == pytest.approx(ols, abs=1e-4)     # it stops within 0.1 s.d. (0.3 here)
    cov = res.covariance_z * np.outer(step, step)
    # the probes' 0.01-unit offsets move the residuals a little (S_model of about 1e-4)
    assert cov == pytest.approx(np.linalg.inv(X.T @ X), rel=1e-3)
    assert res.misfit == 1.0 and res.converged
    assert np.all(np.abs(fitted - true) < 3 * np.sqrt(np.diag(cov)))


def test_a_jump_in_the_residuals_within_a_step_does_not_make_the_slope():
    """Residuals linear in z but for a jump 0.6 of a step below the point (as the knee as
    built makes the figures jump: docs/fit.md): the Jacobian there is the slope beside the
    point (its sides over half the step agree), not the jump over the step; a linear model
    without the jump keeps its unit step (4 walks for two parameters)."""
    from maxloop.sim.studies.least_squares import jacobian

    x = np.linspace(0, 1, 64)
    jump = 40.0 * np.cos(5 * x)                      # 40 standard errors at each residual: a jump

    def evaluate(points, what):
        return [z[0] * x + z[1] * x ** 2 + (jump if z[0] < -0.6 else 0.0) for z in points]

    z = np.zeros(2)
    (r0,) = evaluate([z], "start")
    J, walks, steps = jacobian(evaluate, z, r0)
    assert J == pytest.approx(np.column_stack([x, x ** 2]), abs=1e-12)
    assert walks == 6 and list(steps) == [0.5, 1.0]
    J, walks, steps = jacobian(lambda pts, what: [p[0] * x + p[1] * x ** 2 for p in pts], z, x * 0)
    assert J == pytest.approx(np.column_stack([x, x ** 2]), abs=1e-12)
    assert walks == 4 and list(steps) == [1.0, 1.0]


def test_a_parameter_the_residuals_do_not_see_is_not_determined():
    from maxloop.sim.studies.least_squares import levenberg_marquardt

    x = np.linspace(0, 1, 10)

    def evaluate(points, what):
        return [z[0] * x - x for z in points]                # z[1] changes nothing

    res = levenberg_marquardt(evaluate, 2)
    assert list(res.determined) == [True, False] and math.isnan(res.sd_z[1])


def test_the_identifiability_report_finds_the_direction_two_correlated_parameters_share():
    """Two parameters that the residuals see almost only through their sum: each alone is
    determined over 10 times better than jointly (the inflation), the worst direction is near
    their difference, and on a linear model the walked profile is the linearised one, its rise
    above the minimum growing as t^2. The verdicts: under one step determined, under ten weakly."""
    from maxloop.host.fit_identify import identify, verdict
    from maxloop.sim.studies.least_squares import levenberg_marquardt

    rng = np.random.default_rng(3)
    x = np.linspace(0, 1, 50)
    y = 1.0 * x + rng.normal(size=x.size)

    def model(z):
        return (z[0] + z[1]) * x + 0.1 * (z[0] - z[1]) * x ** 2 - y

    res = levenberg_marquardt(lambda pts, what: [model(z) for z in pts], 2)
    ident = identify(res.covariance_z, res.z, res.residuals, res.jacobian,
                     lambda pts: [model(z) for z in pts])
    assert ident.correlation[0, 1] < -0.99
    assert np.all(ident.inflation > 10)
    assert min(abs(ident.direction)) > 0.6 and ident.direction[0] * ident.direction[1] < 0
    assert ident.direction_sd_steps == pytest.approx(np.sqrt(np.linalg.eigvalsh(res.covariance_z)[-1]))
    for pt in ident.profile:
        assert pt.cost == pytest.approx(pt.linear_cost, rel=1e-9)
    rise = [pt.cost - res.cost for pt in ident.profile]
    assert rise[3] == pytest.approx(rise[4] / 4, rel=1e-3) and rise[2] == pytest.approx(0, abs=1e-9)
    assert [verdict(s) for s in (0.5, 3.0, 30.0, math.nan)] == \
        ["determined", "weakly", "not determined", "not determined"]


def test_the_default_set_leaves_out_a_candidate_the_figures_do_not_determine():
    """Of three candidates, two seen almost only through their sum and one alone: one of the
    pair is left out (inflation over 2), then the other two are kept (their inflation near 1);
    a candidate the figures barely see (s.d. over one step) is left out whatever its
    correlation."""
    from maxloop.host.fit_screen import MAX_INFLATION, Screening, choose

    x = np.linspace(0, 1, 50)
    rng = np.random.default_rng(4)
    probes = [1e-3 * rng.normal(size=x.size) for _ in range(8)]   # no model noise to speak of
    pair = np.column_stack([10 * x, 10 * x + 0.5 * x ** 2, 10 * np.cos(3 * x)])
    rounds = choose(pair, probes, probes, np.eye(x.size))
    assert len(rounds) == 2 and rounds[0].left_out in (0, 1)
    assert rounds[0].inflation[rounds[0].left_out] > MAX_INFLATION
    assert sorted(rounds[-1].indices) == sorted({0, 1, 2} - {rounds[0].left_out})
    assert all(s < 1 and i <= MAX_INFLATION for s, i in zip(rounds[-1].sd_steps, rounds[-1].inflation))
    screening = Screening(("a", "b", "c"), rounds, 0)
    assert "inflation" in screening.why_left_out(rounds[0].left_out) and screening.why_left_out(2) == ""
    faint = np.column_stack([10 * x, 0.05 * np.cos(3 * x)])
    rounds = choose(faint, probes, probes, np.eye(x.size))
    assert rounds[0].left_out == 1 and rounds[0].sd_steps[1] > 1 and rounds[-1].indices == (0,)


def test_the_fitted_file_changes_only_the_named_keys_in_their_sections():
    from maxloop.host.fit_report import with_values
    from maxloop.sim.plant.params import params_from_mapping

    text = DEFAULT_PARAMS_PATH.read_text()
    out = with_values(text, {COM: 0.00333, STIFFNESS: 7000.5}, note="fitted")
    import tomllib
    doc = tomllib.loads(out)
    params_from_mapping(doc, "fitted")                      # it still loads and checks
    old = tomllib.loads(text)
    assert doc["body"]["com_forward_m"] == 0.00333
    assert doc["thigh"]["com_forward_m"] == old["thigh"]["com_forward_m"]   # same key, another section
    assert doc["muscle_fit"]["stiffness_per_mpa_n_m"] == 7000.5
    changed = [a for a, b in zip(out.splitlines(), text.splitlines()) if a != b]
    assert len(changed) == 2 and all("# fitted" in line for line in changed)


# ---- recovery --------------------------------------------------------------------------------
# The tolerances: the fitted value within 3 of its own s.d. of the truth, and within 1 % (the
# stiffness) and 0.3 mm (the CoM: a fifth of its perturbation); the s.d. at most a third of
# that tolerance, so that the 3 s.d. cannot be met by an interval as wide as the perturbation.
# Measured: docs/fit.md, "Recovery".
STIFFNESS_TOLERANCE_FRACTION = 0.01
COM_TOLERANCE_M = 0.0003


@pytest.mark.slow
def test_a_fit_recovers_the_parameters_a_simulated_log_was_made_with(perturbed_log, tmp_path, capsys):
    log_dir, truth = perturbed_log
    out = tmp_path / "fit"
    assert main(["fit", str(log_dir), "--fit", STIFFNESS, "--fit", COM, "--jobs", "2",
                 "--skip-steps", str(SKIP_STEPS), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert STIFFNESS in text and "figures: the log against the model" in text   # both tables
    doc = json.loads((out / "fit.json").read_text())
    got = {p["name"]: p for p in doc["parameters"]}
    for name, tolerance in ((STIFFNESS, STIFFNESS_TOLERANCE_FRACTION * truth[STIFFNESS]),
                            (COM, COM_TOLERANCE_M)):
        p = got[name]
        error = p["value"] - truth[name]
        assert abs(error) <= 3 * p["sd"], (name, p, truth[name])
        assert abs(error) <= tolerance, (name, p, truth[name])
        assert 0 < p["sd"] <= tolerance / 3, (name, p)      # an interval narrower than the tolerance
    fit = doc["fit"]
    assert fit["converged"] and fit["cost"] < fit["cost_start"] / 100
    assert all(h in (1.0, 0.5, 0.25) for h in fit["jacobian_steps"])
    # every scalar figure within 3 of the fit's own residual scale (s2 = cost / dof: the walks'
    # jitter makes it more than 1; measured on the calibrated default 2.29, largest residual 3.3)
    scale = 3.0 * max(1.0, fit["s2"]) ** 0.5
    assert all(abs(r["residual"]) < scale for r in doc["residuals"].values() if r["points"] == 1)
    assert np.array(doc["covariance"]).shape == (2, 2)
    assert doc["figures"]["log"]["steps"] == doc["figures"]["fitted_model"]["steps"]
    rows = list(csv.DictReader((out / "fit.csv").open()))
    assert [r["name"] for r in rows] == [STIFFNESS, COM]
    import tomllib
    fitted = tomllib.loads((out / "fitted.toml").read_text())
    assert fitted["body"]["com_forward_m"] == got[COM]["value"]
    assert fitted["calibrated"][COM].startswith("fitted by maxloop fit to ")   # marked as such
    assert (out / "fit.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_the_default_set_is_what_the_figures_determine(perturbed_log, tmp_path, capsys):
    """`maxloop fit LOG` without --fit fits, of the six candidates, those the screening at the
    start keeps (s.d. under a step, inflation at most 2 among the kept), says why each other
    one was left out, and the fit then finds every kept one determined. Which are kept is the
    log's to say (not written here: the model's physics may change); at least one is."""
    from maxloop.host.fit import DEFAULT_CANDIDATES
    from maxloop.host.fit_screen import MAX_INFLATION

    log_dir, _ = perturbed_log
    out = tmp_path / "fit"
    assert main(["fit", str(log_dir), "--jobs", "2", "--skip-steps", str(SKIP_STEPS),
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "the default set" in text and "left out" in text
    doc = json.loads((out / "fit.json").read_text())
    scr = doc["screening"]
    assert scr["candidates"] == list(DEFAULT_CANDIDATES)
    assert [p["name"] for p in doc["parameters"]] == scr["fitted"] and scr["fitted"]
    assert set(scr["left_out"]) == set(DEFAULT_CANDIDATES) - set(scr["fitted"])
    last = scr["rounds"][-1]
    assert last["left_out"] is None and last["names"] == scr["fitted"]
    assert all(s < 1 and i <= MAX_INFLATION for s, i in zip(last["sd_steps"], last["inflation"]))
    for rnd in scr["rounds"][:-1]:           # each left out candidate failed the rule when it was
        k = rnd["names"].index(rnd["left_out"])
        sd, inflation = rnd["sd_steps"][k], rnd["inflation"][k]      # None: not seen at all
        assert sd is None or sd >= 1 or inflation > MAX_INFLATION, rnd
    assert all(p["verdict"] == "determined" for p in doc["identifiability"]["parameters"])


# ---- error bars that hold -------------------------------------------------------------------
# Short logs (12 s: about 13 steps, 4 launch steps left out, 4-5 fitted on each leg) keep 20
# fits (about 200 walks each, on a pool of 2 workers) to 8-13 min on this 2-core machine;
# the perturbations are about those of the recovery test. Measured: 39 of 40 within 2 s.d. on the
# knee as built, 39 of 40 on the ideal knee
# (docs/fit.md, "Coverage"; before the log's one-walk jitter was in the s.d., 33).
COVERAGE_LOGS = 20
COVERAGE_SECONDS = "12"
COVERAGE_SKIP_STEPS = 4
STIFFNESS_SPREAD_FRACTION = 0.08      # the log's stiffness: the default's within +-8 %
COM_SPREAD_M = 0.0015                 # its body CoM: within +-1.5 mm of the default's
COVERAGE_SD = 2.0
COVERAGE_FRACTION = 0.9               # a right s.d.: 2 s.d. hold 95 % of the time


def _random_log(d, k):
    """Log k of the coverage test: its truth drawn from seed 1000 + k, sensor-noise seed k + 1."""
    from maxloop.host.fit_report import with_values

    doc = read_toml(DEFAULT_PARAMS_PATH)
    rng = np.random.default_rng(1000 + k)
    truth = {STIFFNESS: doc["muscle_fit"]["stiffness_per_mpa_n_m"]
             * (1 + rng.uniform(-STIFFNESS_SPREAD_FRACTION, STIFFNESS_SPREAD_FRACTION)),
             COM: doc["body"]["com_forward_m"] + rng.uniform(-COM_SPREAD_M, COM_SPREAD_M)}
    params = d / f"truth-{k}.toml"
    params.write_text(with_values(DEFAULT_PARAMS_PATH.read_text(), truth))
    assert main(["sim", "--params", str(params), "--seconds", COVERAGE_SECONDS, "--seed", str(k + 1),
                 "--no-spread", "--no-plots", "--out", str(d / f"log-{k}")]) == 0
    return d / f"log-{k}", truth


@pytest.mark.slow
def test_the_fits_error_bars_hold_over_randomly_perturbed_logs(tmp_path, capsys):
    """Over 20 simulated logs of randomly perturbed robots, each fitted parameter's truth is
    within 2 of its s.d. in at least 90 % of the fits, and no s.d. is as wide as the recovery
    test's tolerance (1 %, 0.3 mm), a fifth of the perturbations: the coverage is not bought
    with intervals that cover everything."""
    from maxloop.host.fit import Fitter, parse_parameter, read_log
    from maxloop.sim.studies.executor import Executor

    doc = read_toml(DEFAULT_PARAMS_PATH)
    source = str(DEFAULT_PARAMS_PATH)
    parameters = [parse_parameter(n, doc) for n in (STIFFNESS, COM)]
    within, rows = [], []
    with Executor(2, None, None) as ex:
        for k in range(COVERAGE_LOGS):
            log_dir, truth = _random_log(tmp_path, k)
            capsys.readouterr()
            fit = Fitter(read_log(log_dir, doc, source, COVERAGE_SKIP_STEPS), doc, source,
                         parameters).run(ex)
            for i, (name, tolerance) in enumerate(((STIFFNESS, STIFFNESS_TOLERANCE_FRACTION * truth[STIFFNESS]),
                                                   (COM, COM_TOLERANCE_M))):
                z = (fit.values[i] - truth[name]) / fit.sd[i]
                rows.append((k, name, truth[name], float(fit.values[i]), float(fit.sd[i]), z))
                assert 0 < fit.sd[i] < tolerance, rows[-1]
                within.append(abs(z) <= COVERAGE_SD)
    fraction = float(np.mean(within))
    with capsys.disabled():         # the measured coverage, for docs/fit.md ("Coverage")
        print(f"\ncoverage: {fraction:.3f} within {COVERAGE_SD:g} s.d.; largest |error| / s.d. "
              f"{max(abs(r[-1]) for r in rows):.2f}; mean {np.mean([abs(r[-1]) for r in rows]):.2f}")
        for r in rows:
            print("  log %d %s truth %.6g fitted %.6g +- %.3g (%+.2f s.d.)" % r)
    assert fraction >= COVERAGE_FRACTION, (fraction, [r for r in rows if abs(r[-1]) > COVERAGE_SD])


# Haswell and Zen add alike (the same bits for J'J and a solve here); Sandybridge adds in
# another order, as SkylakeX does, and runs where SkylakeX cannot (an AMD EPYC: no AVX-512)
BLAS_KERNELS = ("Haswell", "SkylakeX", "Zen", "Sandybridge")


def _kernel_runs_here(kernel):
    """Whether this CPU can run OpenBLAS's `kernel` (SkylakeX needs AVX-512: an AMD EPYC stops
    with an illegal instruction)."""
    import os
    import signal
    import subprocess
    import sys

    probe = "import numpy as np; a = np.ones((300, 300)); print(float((a @ a)[0, 0]))"
    out = subprocess.run([sys.executable, "-c", probe], env={**os.environ, "OPENBLAS_CORETYPE": kernel},
                         capture_output=True, text=True)
    if out.returncode == -signal.SIGILL:
        return False
    assert out.returncode == 0 and out.stdout.strip() == "300.0", out.stderr
    return True


@pytest.mark.slow
def test_the_fit_is_the_same_under_every_blas_kernel(tmp_path):
    """The same fit under OpenBLAS's Haswell, SkylakeX, Zen and Sandybridge kernels, each in its
    own process: the fitted values within 0.1 of their s.d. of one another, and the s.d. too.
    A reduced fit (a 12 s log, 5 iterations) of single walks (--average 1), where a last-bit
    difference of a candidate grows most: with the search's sums and solve in BLAS, Zen and
    Sandybridge ended 0.20 and 0.29 s.d. apart on it; now the values are the same to the last
    bit (docs/fit.md). A kernel this CPU cannot run is left out; at least two must run."""
    import os
    import subprocess
    import sys

    log_dir, _ = _random_log(tmp_path, 0)
    runs = {}
    for kernel in BLAS_KERNELS:
        if not _kernel_runs_here(kernel):
            continue
        out = tmp_path / f"fit-{kernel}"
        done = subprocess.run(
            [sys.executable, "-m", "maxloop.host.cli", "fit", str(log_dir), "--fit", STIFFNESS,
             "--fit", COM, "--skip-steps", str(COVERAGE_SKIP_STEPS), "--average", "1",
             "--max-iterations", "5", "--jobs", "1", "--out", str(out)],
            env={**os.environ, "OPENBLAS_CORETYPE": kernel}, capture_output=True, text=True)
        assert done.returncode == 0, (kernel, done.stderr[-2000:])
        runs[kernel] = json.loads((out / "fit.json").read_text())["parameters"]
    assert len(runs) >= 2, runs.keys()
    first, *others = runs.values()
    for other in others:
        for a, b in zip(first, other):
            assert abs(a["value"] - b["value"]) <= 0.1 * a["sd"], (a, b)
            assert abs(a["sd"] - b["sd"]) <= 0.1 * a["sd"], (a, b)


# ---- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize("fit, words", [
    ("muscle_fit.stifness_per_mpa_n_m", "did you mean 'stiffness_per_mpa_n_m'"),
    ("musclefit.preload_m", "no section [musclefit]"),
    ("preload_m", "not a parameter of the file"),
    ("telemetry_units.encoder_sign", "is not a number"),
    ("gait_metrics.steady_skip_steps", "whole number"),
    ("muscle_model.force_zero_mpa", "no relative step"),
    ("body.com_forward_m:-1", "positive"),
    ("body.com_forward_m:abc", "not a number"),
])
def test_a_parameter_that_cannot_be_fitted_is_one_clear_message(fit, words, tmp_path, capsys):
    code = main(["fit", str(tmp_path), "--fit", fit, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and words in err and "fix:" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_a_directory_without_telemetry_is_refused(tmp_path, capsys):
    assert main(["fit", str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "no telemetry.bin" in err and "fix:" in err
    assert main(["fit", str(tmp_path / "nowhere")]) == 2
    assert "is not a directory" in capsys.readouterr().err


def test_a_log_too_short_for_a_fit_says_how_long_it_must_be(tmp_path, capsys):
    assert main(["sim", "--seconds", "6", "--no-plots", "--out", str(tmp_path / "log")]) == 0
    capsys.readouterr()
    assert main(["fit", str(tmp_path / "log"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "a fit needs at least 3 on each stance leg" in err and "record a longer walk" in err
    assert not (tmp_path / "x").exists()


def test_an_average_of_no_walks_is_refused(tmp_path, capsys):
    assert main(["fit", str(tmp_path), "--average", "0"]) == 2
    err = capsys.readouterr().err
    assert "--average 0" in err and "fix:" in err


def test_a_parameter_fitted_twice_is_refused(tmp_path, capsys):
    assert main(["fit", str(tmp_path), "--fit", COM, "--fit", COM + ":0.001"]) == 2
    assert "fitted twice" in capsys.readouterr().err


def test_a_start_file_that_does_not_load_is_refused_before_the_log_is_read(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(DEFAULT_PARAMS_PATH.read_text().replace("mass_kg = 8.0", "mass_kg = -8.0", 1))
    assert main(["fit", str(tmp_path / "nowhere"), "--params", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "mass_kg" in err and "fix:" in err and "not a directory" not in err
