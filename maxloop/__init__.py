"""maxloop: firmware-in-the-loop testbed for Max, a passive dynamic walker with a bisecting hip.

One import name for the project's Python. The folders stay where the design puts them and the
build maps them into this package (meson.build):

    maxloop.core       core/      errors, the parameter-file reader
    maxloop.firmware   binding/   the firmware library's binding (host build and PIC image)
    maxloop.sim        sim/       the plant, the co-simulation loop, the studies
    maxloop.host       host/      the PC side: telemetry, link, reports, the command line

The public API (docs/api.md): `maxloop.walk()` -> `maxloop.Walk`, `maxloop.assert_walk()`,
`maxloop.Floor` (`Floor.parse("step:3:-0.003")`), and the pytest plugin `maxloop.pytest_plugin`
(fixtures `walk`, `baseline_walk`, `maxloop_firmware`). They load when first used: `import
maxloop` itself imports nothing else.
"""
from __future__ import annotations

from typing import Any

__all__ = ["walk", "Walk", "assert_walk", "Floor"]


def __getattr__(name: str) -> Any:
    if name in ("walk", "Walk", "assert_walk"):
        from maxloop import api
        return getattr(api, name)
    if name == "Floor":
        from maxloop.sim.plant.floor import Floor
        return Floor
    raise AttributeError(f"module 'maxloop' has no attribute {name!r}")
