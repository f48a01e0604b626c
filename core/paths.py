"""Where maxloop's files are: found through `importlib.resources`, never from a module's `__file__`.

The same calls serve an installed wheel and the editable install of a checkout (`make venv`):
- `package_file(package, *parts)`: a file the package holds (a parameter file, a firmware
  header, a C library). In a wheel it is under site-packages/maxloop/; in an editable install
  meson-python maps it to the checkout's file or, for a library, to its build in .venv/meson/.
- `source_root()`: the tree the firmware's and the engine's C sources are in, laid out as in
  the checkout (`firmware/src`, `firmware/bsp/host`, `sim/native`): the checkout, or the copy
  the wheel carries in site-packages/maxloop/.
- `checkout()`: the git checkout maxloop runs from (an editable install), or None (a wheel).
- `build_dir()`: where the Makefile's builds are (`build/`: the sanitizer builds, the PIC image,
  the gpsim shim): the checkout's; for an installed package, `build/` of the current folder.
"""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def package_file(package: str, *parts: str) -> Path:
    """The file `parts` of `package` on disk; a path that does not exist if the install has
    no such file (the caller's own check then says what is missing)."""
    found = files(package).joinpath(*parts)
    if isinstance(found, Path):
        return found
    # meson-python's editable view of a file it does not hold, or a directory
    return Path(f"<{package} has no>", *parts)


def source_root() -> Path:
    """The tree holding firmware/src, firmware/bsp/host and sim/native."""
    return package_file("maxloop.firmware", "src", "params_list.h").parents[2]


def checkout() -> Path | None:
    """The maxloop checkout of an editable install, None in an installed wheel."""
    root = source_root()
    return root if (root / "pyproject.toml").is_file() and (root / "meson.build").is_file() else None


def build_dir() -> Path:
    """The Makefile's build folder (see the module text)."""
    return (checkout() or Path.cwd()) / "build"
