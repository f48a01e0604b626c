"""Where a result came from: code, firmware, Python, command line, parameter file.

`provenance(...)` returns the `provenance` section that `maxloop sim` writes into run.json
and the studies into their JSON (docs/provenance.md): the git commit of the maxloop checkout
and whether its tree was dirty, the maxloop version, the sha256 of the firmware library (and
of a PIC image where one is used), Python and the versions of the packages, the command line,
and the parameter file with its sha256 (a copy is written beside the results as params.toml).
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import importlib.metadata
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

from maxloop.core.paths import checkout

# The distributions whose versions a result records: maxloop's dependencies and test tools.
PACKAGES = ("numpy", "scipy", "pymunk", "cffi", "rich", "matplotlib", "pillow", "pyserial",
            "mcap", "pytest")
PARAMS_COPY = "params.toml"


def maxloop_version() -> str:
    return importlib.metadata.version("maxloop")     # maxloop runs installed (make venv: editable)


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _git(args: Sequence[str], repo: Path) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True,
                             timeout=20, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def git_state(repo: Path | None = None) -> dict[str, Any]:
    """{commit, dirty, describe} of `repo` (default: the checkout maxloop runs from); commit
    None when there is no git checkout (an installed wheel, an sdist)."""
    repo = repo or checkout()
    commit = _git(["rev-parse", "HEAD"], repo) if repo is not None else None
    if commit is None:
        return {"commit": None, "dirty": None, "describe": None}
    status = _git(["status", "--porcelain", "--untracked-files=no"], repo)
    return {"commit": commit, "dirty": bool(status), "describe": _git(["describe", "--always", "--dirty"], repo)}


def package_versions(names: Sequence[str] = PACKAGES) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def version_line() -> str:
    """`maxloop --version`: the version and the checkout's commit."""
    git = git_state()
    where = ""
    if git["commit"]:
        where = f" (git {git['commit'][:12]}{', dirty' if git['dirty'] else ''})"
    return f"maxloop {maxloop_version()}{where}, Python {platform.python_version()}"


def firmware_section(library: Path, origin: Mapping[str, Any] | None = None,
                     pic_image: Path | None = None) -> dict[str, Any]:
    section: dict[str, Any] = {"library": str(library), "library_sha256": sha256_file(library)}
    section.update(origin or {"origin": "build"})
    if pic_image is not None:
        section["pic_image"] = str(pic_image)
        section["pic_image_sha256"] = sha256_file(pic_image)
    return section


def provenance(argv: Sequence[str] | None, *, firmware: Mapping[str, Any] | None = None,
               params_path: Path | None = None, params_copy: str | None = PARAMS_COPY) -> dict[str, Any]:
    """The provenance section (docs/provenance.md); `params_copy` names the copy of the
    parameter file beside the results (None: there is none)."""
    doc: dict[str, Any] = {
        "maxloop_version": maxloop_version(),
        "git": git_state(),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "command_line": ["maxloop", *argv] if argv is not None else list(sys.argv),
        "python": {"version": platform.python_version(),
                   "implementation": platform.python_implementation(),
                   "executable": sys.executable},
        "platform": platform.platform(),
        "packages": package_versions(),
    }
    if firmware is not None:
        doc["firmware"] = dict(firmware)
    if params_path is not None:
        doc["params"] = {"path": str(params_path), "sha256": sha256_file(params_path),
                         "copy": params_copy}
    return doc


def copy_params(params_path: Path, out_dir: Path) -> Path:
    """The parameter file as it was, beside the results (params.toml)."""
    dest = out_dir / PARAMS_COPY
    tmp = out_dir / f".{PARAMS_COPY}.tmp"          # never half a copy under its name
    try:
        shutil.copyfile(params_path, tmp)
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)
    return dest
