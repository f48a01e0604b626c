"""maxloop's pytest plugin: a firmware's closed-loop walks as fixtures (docs/api.md "pytest").

Registered through the `pytest11` entry point, so any project with maxloop installed has it:

    def test_a_3_mm_step_down(walk):
        w = walk(seconds=20, floor="step:3:-0.003")
        assert_walk(w, "speed_m_s>=0.38")        # from maxloop import assert_walk

Fixtures:
- `maxloop_firmware`: the host library under test (a path): the installed package's own, or
  `--maxloop-firmware PATH` (a library, or a source tree built once) or
  `--maxloop-firmware-rev REV` (a git revision, built once and cached as --firmware-rev does);
- `walk`: `maxloop.walk` bound to that firmware (any argument can still be given);
- `baseline_walk`: the same walk on the firmware of `--maxloop-baseline-rev` (default HEAD);
- `maxloop_assert_walk`: `maxloop.assert_walk`, for tests that take their tools as fixtures.
Revisions are taken from `--maxloop-repo DIR` (default: maxloop's checkout when it runs from
one, else the test run's root folder).
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Callable

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    g = parser.getgroup("maxloop", "maxloop: the firmware the walk fixtures run")
    g.addoption("--maxloop-firmware", default=None, metavar="PATH",
                help="host firmware library (or source tree, built once) that the walk fixture "
                     "runs (default: the installed maxloop's own)")
    g.addoption("--maxloop-firmware-rev", default=None, metavar="REV",
                help="run the walk fixture on the firmware of this git revision (built once, cached)")
    g.addoption("--maxloop-baseline-rev", default="HEAD", metavar="REV",
                help="the git revision baseline_walk runs (default HEAD)")
    g.addoption("--maxloop-repo", default=None, metavar="DIR",
                help="the git repository of the revisions (default: maxloop's checkout, or the "
                     "test run's root folder)")


def _repo(config: pytest.Config) -> Path:
    from maxloop.core.paths import checkout
    given = config.getoption("--maxloop-repo")
    return Path(given) if given else (checkout() or Path(config.rootpath))


def _choice(config: pytest.Config, spec: str | None, rev: str | None) -> Any:
    from maxloop.core.errors import UserError
    from maxloop.host.fwrev import build_revision, firmware_from
    try:
        if rev is not None:
            return build_revision(rev, _repo(config))
        return firmware_from(Path(spec) if spec is not None else None)
    except UserError as err:
        raise pytest.UsageError(f"maxloop: {err}") from None


@pytest.fixture(scope="session")
def maxloop_firmware(request: pytest.FixtureRequest) -> Path:
    """The host firmware library under test (see the module text)."""
    config = request.config
    path, rev = config.getoption("--maxloop-firmware"), config.getoption("--maxloop-firmware-rev")
    if path is not None and rev is not None:
        raise pytest.UsageError("maxloop: give --maxloop-firmware or --maxloop-firmware-rev, not both")
    return _choice(config, path, rev).library


@pytest.fixture(scope="session")
def maxloop_baseline_firmware(request: pytest.FixtureRequest) -> Path:
    """The host library of --maxloop-baseline-rev (default HEAD), built once."""
    config = request.config
    return _choice(config, None, config.getoption("--maxloop-baseline-rev")).library


@pytest.fixture
def walk(maxloop_firmware: Path) -> Callable[..., Any]:
    """`maxloop.walk` on the firmware under test."""
    from maxloop import walk as walk_
    return functools.partial(walk_, firmware=maxloop_firmware)


@pytest.fixture
def baseline_walk(maxloop_baseline_firmware: Path) -> Callable[..., Any]:
    """`maxloop.walk` on the baseline revision's firmware."""
    from maxloop import walk as walk_
    return functools.partial(walk_, firmware=maxloop_baseline_firmware)


@pytest.fixture
def maxloop_assert_walk() -> Callable[..., None]:
    """`maxloop.assert_walk`: no fall (unless allowed), each requirement met, else an
    AssertionError naming the fall (kind, time, step) or the requirement that failed."""
    from maxloop import assert_walk
    return assert_walk
