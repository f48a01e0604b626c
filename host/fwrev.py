"""Which firmware a walk runs: the checkout's build, another library, or a git revision.

- default: the package's own library (`maxloop/firmware/libmaxloop.so`; in a checkout's
  editable install, its build in .venv/meson/, rebuilt when the sources change);
- `--firmware-lib PATH`: any host library built from maxloop's firmware (its API version and
  structure layout are checked when it is loaded, binding/firmware.py);
- `maxloop.walk(firmware=...)` also takes a source tree (`build_tree`: a checkout's Makefile and
  firmware/, built in `$MAXLOOP_CACHE/fw-rev/tree-<hash of its sources>/`); `firmware_from`
  tells a library, a tree and a revision apart;
- `--firmware-rev REV`: the firmware of a git revision. Its files (`Makefile`, `firmware/`) are
  exported with `git archive` into `$MAXLOOP_CACHE/fw-rev/<tree hash>/` and built there with
  that revision's own Makefile (`make build/host/libmaxloop.so`: gcc, the Makefile's flags).
  The cache is keyed by the revision's tree hash, so a revision is built once, and two commits
  with the same tree share one build. The export is a plain directory, not a `git worktree`:
  it adds nothing to the repository's own worktree list and needs no clean-up.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import tarfile
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from maxloop.core.errors import UserError
from maxloop.core.paths import checkout

# the repository --firmware-rev takes revisions from: this checkout, or the current folder's
REPO_ROOT = checkout() or Path.cwd()
LIB_REL = Path("build") / "host" / "libmaxloop.so"
EXPORTED = ("Makefile", "firmware")       # what a host library is built from
COMPLETE = ".maxloop-complete"


def cache_root() -> Path:
    return Path(os.environ.get("MAXLOOP_CACHE", Path.home() / ".cache" / "maxloop")) / "fw-rev"


@dataclass(frozen=True)
class FirmwareChoice:
    """The library a walk loads and where it came from (provenance `firmware`)."""

    library: Path
    origin: dict[str, Any]

    @property
    def label(self) -> str:
        if "rev" in self.origin:
            return f"{self.origin['rev']} ({self.origin['commit'][:10]})"
        return str(self.library)


def add_firmware_options(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--firmware-lib", type=Path, default=None, metavar="PATH",
                   help="run this host firmware library instead of the package's own")
    g.add_argument("--firmware-rev", default=None, metavar="REV",
                   help="build the firmware of this git revision (cached by its tree hash) and run it")
    p.add_argument("--repo", type=Path, default=REPO_ROOT, metavar="DIR",
                   help="with --firmware-rev: the git repository the revision is in "
                        "(default: this maxloop checkout, or the current folder)")


def _git(repo: Path, *args: str) -> str:
    try:
        out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True,
                             timeout=60)
    except OSError as err:
        raise UserError(f"cannot run git: {err.strerror}", "install git (apt-get install git)") from None
    if out.returncode != 0:
        raise UserError(f"git {' '.join(args)} in {repo}: {out.stderr.strip() or 'failed'}",
                        "give a revision of that repository (a commit, tag, branch, HEAD~1) "
                        "and --repo DIR if it is not this checkout")
    return out.stdout.strip()


def build_revision(rev: str, repo: Path = REPO_ROOT, cache: Path | None = None,
                   log=None) -> FirmwareChoice:
    """The host library of `rev`, built (once per tree hash) from that revision's sources."""
    if rev.startswith("-"):
        raise UserError(f"--firmware-rev {rev!r} is not a revision", "give e.g. HEAD~1 or a commit")
    commit = _git(repo, "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}")
    tree = _git(repo, "rev-parse", f"{commit}^{{tree}}")
    dest = (cache or cache_root()) / tree
    origin = {"origin": "git revision", "rev": rev, "commit": commit, "tree": tree,
              "repo": str(repo), "build_dir": str(dest)}

    def export(tmp: Path) -> None:
        archive = subprocess.run(["git", "-C", str(repo), "archive", "--format=tar", commit,
                                  *EXPORTED], capture_output=True, timeout=120)
        if archive.returncode != 0:
            raise UserError(f"git archive {rev} in {repo}: {archive.stderr.decode().strip()}",
                            "the revision must have a Makefile and firmware/ (maxloop's layout)")
        with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
            tar.extractall(tmp, filter="data")

    return _build_in_cache(dest, export, f"the firmware of {rev} ({commit[:10]}, tree {tree[:10]})",
                           "fix the revision's firmware, or give another --firmware-rev", origin, log)


def build_tree(tree: Path, cache: Path | None = None, log=None) -> FirmwareChoice:
    """The host library of a source tree laid out as maxloop's (a Makefile, firmware/), built
    with its own Makefile in the cache, once per content of the files it is built from."""
    from maxloop.core.source_hash import digest, sources

    tree = Path(tree).resolve()
    if not ((tree / "Makefile").is_file() and (tree / "firmware" / "src").is_dir()):
        raise UserError(f"{tree} is not a firmware source tree (it has no Makefile and firmware/src/)",
                        "give a maxloop checkout or a copy with its Makefile and firmware/")
    key = digest(sources("firmware", tree) + [tree / "Makefile"])
    dest = (cache or cache_root()) / f"tree-{key}"
    origin = {"origin": "source tree", "tree_dir": str(tree), "sources_hash": key,
              "build_dir": str(dest)}

    def copy(tmp: Path) -> None:
        shutil.copyfile(tree / "Makefile", tmp / "Makefile")
        shutil.copytree(tree / "firmware", tmp / "firmware")

    return _build_in_cache(dest, copy, f"the firmware of {tree}", "fix the tree's firmware",
                           origin, log)


def _build_in_cache(dest: Path, fill, what: str, fix: str, origin: dict[str, Any],
                    log=None) -> FirmwareChoice:
    """`dest/build/host/libmaxloop.so`, built once: `fill(tmp)` lays out the sources in a fresh
    folder, its Makefile builds them there, and the folder becomes `dest` when done."""
    lib = dest / LIB_REL
    if (dest / COMPLETE).is_file() and lib.is_file():
        return FirmwareChoice(lib, origin)
    if log:
        log(f"building {what} in {dest}")
    tmp = dest.parent / f".{dest.name}.{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        fill(tmp)
        make = subprocess.run(["make", "-C", str(tmp), "--no-print-directory", str(LIB_REL)],
                              capture_output=True, text=True, timeout=600)
        if make.returncode != 0 or not (tmp / LIB_REL).is_file():
            raise UserError(f"{what} does not build:\n{make.stderr.strip()[-2000:]}", fix)
        (tmp / COMPLETE).write_text(f"{origin}\n")
        if dest.exists() and not ((dest / COMPLETE).is_file() and lib.is_file()):
            shutil.rmtree(dest)   # a build cut short, or its library removed: replace it
        try:
            tmp.rename(dest)
        except OSError:           # another process built the same tree meanwhile
            if not ((dest / COMPLETE).is_file() and lib.is_file()):
                raise
    except OSError as err:
        raise UserError(f"cannot build {what} in {dest}: {err}",
                        "set MAXLOOP_CACHE to a writable directory") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return FirmwareChoice(lib, origin)


def firmware_from(spec: str | os.PathLike[str] | None, repo: Path | None = None,
                  log=None) -> FirmwareChoice:
    """The firmware `maxloop.walk(firmware=...)` names: None (the package's own library), a
    library file, a source tree (built once, `build_tree`) or a git revision of `repo`
    (default: this checkout, or the current folder's; built once, `build_revision`)."""
    from maxloop.firmware.firmware import LIBRARY_PATH

    if spec is None:
        return FirmwareChoice(LIBRARY_PATH, {"origin": "build"})
    path = Path(spec)
    if path.is_file():
        return FirmwareChoice(path.resolve(), {"origin": "library"})
    if path.is_dir():
        return build_tree(path, log=log)
    if isinstance(spec, os.PathLike):
        raise UserError(f"firmware {spec} does not exist",
                        "give a host library (.so), a folder with a Makefile and firmware/, or a "
                        "git revision as a string")
    return build_revision(str(spec), repo or REPO_ROOT, log=log)


def choose_firmware(args: argparse.Namespace, log=None) -> FirmwareChoice:
    """The firmware the options name: --firmware-rev, --firmware-lib, or this checkout's build."""
    from maxloop.firmware.firmware import LIBRARY_PATH

    rev = getattr(args, "firmware_rev", None)
    lib = getattr(args, "firmware_lib", None)
    if rev is not None:
        return build_revision(rev, getattr(args, "repo", REPO_ROOT), log=log)
    if lib is not None:
        if not Path(lib).is_file():
            raise UserError(f"--firmware-lib {lib} is not a file",
                            "give a host library built from maxloop's firmware (make lib)")
        return FirmwareChoice(Path(lib).resolve(), {"origin": "--firmware-lib"})
    if not LIBRARY_PATH.is_file():
        raise UserError(f"firmware library {LIBRARY_PATH} is not built", "run: make lib")
    return FirmwareChoice(LIBRARY_PATH, {"origin": "build"})
