"""Basin of attraction: simple cell mapping over (theta0, theta0_rate, phi0_rate), and the
largest uniform relative error on all three initial conditions that the walker survives.

Cell mapping: the box is cut into n0 x n1 x n2 cells; each cell centre is mapped one step;
the cell that contains the image is the cell's successor (or the sink, when the walker falls
or the image leaves the box). Following successors, every chain ends in the sink or in a
periodic group of cells. The basin is every cell whose chain ends in the group that the fixed
point's cell leads to. The step maps are independent: a `mapper` runs them (the studies'
executor, on a process pool or a Dask cluster).
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from itertools import product

import numpy as np

from maxloop.sim.pointmass.params import PointMassParams
from maxloop.sim.pointmass.stepmap import step

SINK = -1


@dataclass(frozen=True)
class BasinGrid:
    """Cell grid: (low, high, cells) per axis of (theta0, theta0_rate, phi0_rate)."""

    theta0: tuple[float, float, int] = (0.20, 0.80, 20)
    theta0_rate: tuple[float, float, int] = (-0.90, -0.10, 20)
    phi0_rate: tuple[float, float, int] = (-0.80, 1.40, 20)

    @property
    def axes(self) -> tuple[tuple[float, float, int], ...]:
        return (self.theta0, self.theta0_rate, self.phi0_rate)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(a[2] for a in self.axes)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def cell_volume(self) -> float:
        """Volume of one cell in (rad, rad/time, rad/time) units."""
        return float(np.prod([(hi - lo) / n for lo, hi, n in self.axes]))

    def centres(self, axis: int) -> np.ndarray:
        lo, hi, n = self.axes[axis]
        w = (hi - lo) / n
        return lo + w * (np.arange(n) + 0.5)

    def cell_of(self, z) -> int:
        """Flat index of the cell holding z, or SINK outside the box."""
        idx = []
        for (lo, hi, n), v in zip(self.axes, z):
            i = int(np.floor((v - lo) / (hi - lo) * n))
            if not 0 <= i < n:
                return SINK
            idx.append(i)
        return int(np.ravel_multi_index(idx, self.shape))

    def centre_of(self, cell: int) -> np.ndarray:
        idx = np.unravel_index(cell, self.shape)
        return np.array([self.centres(a)[i] for a, i in enumerate(idx)])

    def all_centres(self) -> np.ndarray:
        g = np.meshgrid(*(self.centres(a) for a in range(3)), indexing="ij")
        return np.stack([x.ravel() for x in g], axis=1)


@dataclass
class Basin:
    grid: BasinGrid
    successor: np.ndarray          # flat cell -> flat cell or SINK
    label: np.ndarray              # flat cell -> attractor group id or SINK
    groups: list[list[int]]        # periodic groups of cells
    target_group: int              # group the fixed point leads to (SINK if none)
    fixed_point: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def in_basin(self) -> np.ndarray:
        """Boolean array of grid shape: the cell's chain ends at the fixed point's group."""
        ok = (self.label == self.target_group) if self.target_group != SINK else np.zeros_like(self.label, bool)
        return ok.reshape(self.grid.shape)

    @property
    def fraction(self) -> float:
        return float(self.in_basin.mean())

    @property
    def volume(self) -> float:
        """Basin volume in state units (cells in the basin times the cell volume)."""
        return float(self.in_basin.sum()) * self.grid.cell_volume

    def contains(self, z) -> bool:
        c = self.grid.cell_of(z)
        return c != SINK and bool(self.in_basin.ravel()[c])


def _images(args: tuple[PointMassParams, np.ndarray]) -> list[np.ndarray | None]:
    p, zs = args
    out = []
    for z in zs:
        s = step(z, p)
        out.append(s.z1 if s.ok and s.z1[0] > 0.0 else None)
    return out


def _chunks(zs: np.ndarray, size: int) -> Iterable[np.ndarray]:
    for i in range(0, len(zs), size):
        yield zs[i:i + size]


# How the independent step maps are run: `mapper(fn, items)` yields fn(item) in order. The
# default is this process; the command passes the studies' executor (sim/studies/executor.py:
# a process pool or a Dask cluster), which this layer may not import.
Mapper = Callable[[Callable, list], Iterable]


def _serial(fn: Callable, items: list) -> Iterable:
    return map(fn, items)


def cell_images(p: PointMassParams, grid: BasinGrid, mapper: Mapper | None = None,
                progress: Callable[[int], None] | None = None, chunk: int = 50) -> np.ndarray:
    """One step from every cell centre; returns the successor cell of every cell.
    `progress(n)` is called with the number of cells finished."""
    mapper = mapper or _serial
    centres = grid.all_centres()
    jobs = [(p, c) for c in _chunks(centres, chunk)]
    succ = np.full(grid.size, SINK, dtype=np.int64)
    k = 0
    for images in mapper(_images, jobs):
        for img in images:
            succ[k] = SINK if img is None else grid.cell_of(img)
            k += 1
        if progress:
            progress(len(images))
    return succ


def label_cells(successor: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
    """Follow successor chains: label each cell with the periodic group its chain ends in."""
    n = len(successor)
    label = np.full(n, -2, dtype=np.int64)    # -2: not visited yet
    groups: list[list[int]] = []
    for start in range(n):
        if label[start] != -2:
            continue
        path, on_path = [], {}
        c = start
        while c != SINK and label[c] == -2 and c not in on_path:
            on_path[c] = len(path)
            path.append(c)
            c = int(successor[c])
        if c == SINK:
            lab = SINK
        elif c in on_path:                    # closed a new periodic group
            lab = len(groups)
            groups.append(path[on_path[c]:])
        else:
            lab = int(label[c])
        label[path] = lab
    return label, groups


def basin(p: PointMassParams, z_star, grid: BasinGrid, mapper: Mapper | None = None,
          progress: Callable[[int], None] | None = None) -> Basin:
    """Cell-mapping basin of the gait with fixed point z_star."""
    succ = cell_images(p, grid, mapper, progress)
    label, groups = label_cells(succ)
    z_star = np.asarray(z_star, float)
    c = grid.cell_of(z_star)
    target = SINK if c == SINK else int(label[c])
    if target != SINK:
        # A coarse grid can hold spurious periodic groups near the cycle (the cell centre's
        # image lands back in its own cell although the true orbit moves on). Merge every
        # group whose first cell's true orbit returns to the fixed point.
        for gid, cells in enumerate(groups):
            if gid != target and converges(grid.centre_of(cells[0]), z_star, p):
                label[label == gid] = target
    return Basin(grid, succ, label, groups, target, z_star)


# --- uniform relative error ------------------------------------------------------------

CONVERGED = 1e-6      # |z - z*| (max norm) that counts as back on the cycle
MAX_STEPS = 200


def converges(z0, z_star, p: PointMassParams, max_steps: int = MAX_STEPS) -> bool:
    """Does the walker started at z0 return to the fixed point z_star?"""
    z = np.asarray(z0, float)
    for _ in range(max_steps):
        if z[0] <= 0.0:
            return False
        s = step(z, p)
        if not s.ok:
            return False
        z = s.z1
        if np.max(np.abs(z - z_star)) < CONVERGED:
            return True
    return False


def _box_points(z_star: np.ndarray, eps: float) -> list[np.ndarray]:
    """The 26 corners, edge and face centres of the box z*(1 + eps s), s in {-1, 0, 1}^3."""
    return [z_star * (1.0 + eps * np.array(s)) for s in product((-1, 0, 1), repeat=3) if any(s)]


def _box_ok(args) -> bool:
    p, z_star, eps = args
    return all(converges(z, z_star, p) for z in _box_points(z_star, eps))


def uniform_relative_error(p: PointMassParams, z_star, *, step_eps: float = 0.01, max_eps: float = 1.0,
                           bisections: int = 6, mapper: Mapper | None = None, batch: int = 1,
                           progress: Callable[[int], None] | None = None) -> float:
    """The largest eps such that for every tested eps' <= eps the walker recovers from all 26
    points z*(1 + eps' s), s in {-1,0,1}^3 (each initial condition off by up to eps' of its
    value, in any combination of signs). Scans eps in steps of step_eps, then bisects the
    first failing interval."""
    z_star = np.asarray(z_star, float)
    mapper = mapper or _serial
    levels = list(np.arange(step_eps, max_eps + 1e-12, step_eps))
    good, bad = 0.0, None
    batch = max(1, batch)         # levels tried at once: one per worker
    i = 0
    while i < len(levels) and bad is None:
        chunk = levels[i:i + batch]
        results = list(mapper(_box_ok, [(p, z_star, e) for e in chunk]))
        for e, ok in zip(chunk, results):
            if progress:
                progress(1)
            if ok and bad is None:
                good = e
            elif bad is None:
                bad = e
        i += batch
    if bad is None:
        return float(good)
    for _ in range(bisections):
        mid = 0.5 * (good + bad)
        if _box_ok((p, z_star, mid)):
            good = mid
        else:
            bad = mid
        if progress:
            progress(1)
    return float(good)
