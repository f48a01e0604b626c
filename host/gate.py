"""The gate: does a run pass? Requirements on summary figures, a fall, and the exit code.

A requirement is written `NAME OP NUMBER`, e.g. `speed_m_s>=0.38` or
`end_state.body_rate_rad_s<1.3`: NAME is a key of summary.json (dotted for a nested one),
OP one of >= <= > < == !=, NUMBER a decimal number. It is parsed by a regular expression
and compared with the `operator` module; nothing is ever handed to `eval`.

Exit codes of every command (docs/gate.md; host/cli.py maps the exceptions to them):

    0  passed
    1  the walk failed its gate: it fell (without --allow-fall), stopped (without
       --allow-stop), a requirement failed, the cycle is unstable or has no estimate, or two
       runs differ beyond the tolerance
    2  user error (a bad option, expression, unknown name, file)
    3  the machine failed the run (a worker or the scheduler lost, the disk full, out of
       memory, a toolchain that broke); what was done is kept, the reason is one line
    130 interrupted (Ctrl-C)
"""
from __future__ import annotations

import math
import operator
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

from maxloop.core.errors import UserError

EXIT_PASSED = 0
EXIT_FAILED = 1
EXIT_USER_ERROR = 2
EXIT_MACHINE = 3
EXIT_INTERRUPTED = 130

OPERATORS: dict[str, Callable[[float, float], bool]] = {
    ">=": operator.ge, "<=": operator.le, "==": operator.eq, "!=": operator.ne,
    ">": operator.gt, "<": operator.lt,
}
# NAME: letters, digits, _ and dots; OP: the longest first; NUMBER: a float literal
_PATTERN = re.compile(
    r"^\s*(?P<name>[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)\s*"
    r"(?P<op>>=|<=|==|!=|>|<)\s*"
    r"(?P<number>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*$")
FIX = ("write NAME OP NUMBER with NAME a summary.json key (docs/sim.md), OP one of "
       ">= <= > < == != and NUMBER a number, e.g. --require 'speed_m_s>=0.38'")


@dataclass(frozen=True)
class Requirement:
    """One `NAME OP NUMBER` requirement."""

    name: str
    op: str
    number: float

    @property
    def text(self) -> str:
        return f"{self.name}{self.op}{self.number:g}"


def parse_requirement(text: str) -> Requirement:
    """`NAME OP NUMBER` -> Requirement; anything else is a UserError naming the expression."""
    m = _PATTERN.match(text)
    if m is None:
        raise UserError(f"--require {text!r} is not NAME OP NUMBER", FIX)
    number = float(m["number"])
    if not math.isfinite(number):
        raise UserError(f"--require {text!r}: the number is not finite", FIX)
    return Requirement(m["name"], m["op"], number)


def parse_requirements(texts: Iterable[str] | None) -> list[Requirement]:
    return [parse_requirement(t) for t in (texts or [])]


_MISSING = object()


def lookup(doc: Mapping[str, Any], dotted: str) -> Any:
    """The value of a dotted key, or _MISSING when a part of it is no key."""
    value: Any = doc
    for part in dotted.split("."):
        if not isinstance(value, Mapping) or part not in value:
            return _MISSING
        value = value[part]
    return value


def known_names(doc: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Every dotted key of `doc` whose value is a number, a bool or None (a figure)."""
    names = []
    for key, value in doc.items():
        if isinstance(value, Mapping):
            names += known_names(value, f"{prefix}{key}.")
        elif value is None or isinstance(value, (bool, int, float)):
            names.append(prefix + key)
    return names


def check_names(requirements: Sequence[Requirement], names: Iterable[str], what: str) -> None:
    """Refuse a requirement on a name that is not among `names` (a UserError, exit 2)."""
    names = list(names)
    for req in requirements:
        if req.name not in names:
            close = [n for n in names if req.name.split(".")[-1] in n or n in req.name]
            hint = f"did you mean {', '.join(close[:4])}? " if close else ""
            raise UserError(f"--require {req.text}: {req.name!r} is not a key of {what}",
                            f"{hint}names: {', '.join(names)}")


@dataclass(frozen=True)
class Check:
    """One line of the gate: what was checked, the value found, whether it passed."""

    what: str
    value: Any
    passed: bool
    why: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {"check": self.what, "value": self.value, "passed": self.passed, "why": self.why}


@dataclass(frozen=True)
class Gate:
    checks: tuple[Check, ...] = field(default_factory=tuple)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]

    @property
    def exit_code(self) -> int:
        return EXIT_PASSED if self.passed else EXIT_FAILED

    def as_dict(self) -> dict[str, Any]:
        return {"passed": self.passed, "checks": [c.as_dict() for c in self.checks]}


def check_requirement(doc: Mapping[str, Any], req: Requirement, what: str = "summary.json") -> Check:
    value = lookup(doc, req.name)
    if value is _MISSING:
        check_names([req], known_names(doc), what)   # raises: an unknown name is a user error
    if value is None:
        return Check(req.text, None, False, f"{req.name} is undefined in this run (no steady steps?)")
    if isinstance(value, bool):
        value = int(value)
    if not isinstance(value, (int, float)):
        raise UserError(f"--require {req.text}: {req.name} is {value!r}, not a number",
                        "require a numeric key of " + what)
    if isinstance(value, float) and math.isnan(value):
        return Check(req.text, None, False, f"{req.name} is not a number in this run")
    ok = OPERATORS[req.op](value, req.number)
    return Check(req.text, value, ok, "" if ok else f"{req.name} = {value:g}")


# A walker that stands still does not fall: the gate also asks that it kept walking, at this
# rate at least (the reference gait steps at 1.2 Hz; a walker at half that is failing), after
# the launch allowance, and that it never went stall_timeout_s without a heel strike.
MIN_STEP_RATE_HZ = 0.5
LAUNCH_ALLOWANCE_S = 3.0


def stop_check(summary: Mapping[str, Any], allow_stop: bool) -> Check | None:
    """"kept walking": no stall (`stopped_time_s`) and, where the walk's duration is known,
    at least MIN_STEP_RATE_HZ steps per second after LAUNCH_ALLOWANCE_S. None after a fall
    (the fall is the verdict)."""
    if summary.get("fell"):
        return None
    steps = int(summary.get("steps") or 0)
    stopped_s = summary.get("stopped_time_s")
    duration_s = summary.get("duration_s")
    allowed = max(0, int(MIN_STEP_RATE_HZ * ((duration_s or 0.0) - LAUNCH_ALLOWANCE_S)))
    if stopped_s is not None:
        why = f"stopped at {stopped_s:.2f} s after {steps} steps (no heel strike for the stall timeout)"
    elif duration_s is not None and steps < allowed:
        why = (f"{steps} steps in {duration_s:.1f} s, fewer than the {allowed} that "
               f"{MIN_STEP_RATE_HZ:g} steps/s after the first {LAUNCH_ALLOWANCE_S:g} s allow")
    else:
        why = ""
    name = "kept walking" if not allow_stop else "kept walking (--allow-stop: not required)"
    return Check(name, steps, allow_stop or not why, why)


def gate_summary(summary: Mapping[str, Any], requirements: Sequence[Requirement],
                 allow_fall: bool = False, what: str = "summary.json",
                 allow_stop: bool = False) -> Gate:
    """The gate of one walk: it did not fall (unless allowed), kept walking (unless allowed)
    and meets every requirement."""
    fell = bool(summary.get("fell"))
    checks = [Check("no fall" if not allow_fall else "no fall (--allow-fall: not required)",
                    fell, allow_fall or not fell,
                    f"fell ({summary.get('fall_kind')}) at {summary.get('fall_time_s') or 0:.2f} s"
                    if fell else "")]
    stop = stop_check(summary, allow_stop)
    if stop is not None:
        checks.append(stop)
    checks += [check_requirement(summary, r, what) for r in requirements]
    return Gate(tuple(checks))


def describe(gate: Gate) -> str:
    """One line: PASSED, or FAILED and what failed."""
    if gate.passed:
        return "gate: passed (" + ", ".join(c.what for c in gate.checks) + ")"
    return "gate: FAILED: " + "; ".join(f"{c.what} ({c.why})" if c.why else c.what
                                        for c in gate.failures)
