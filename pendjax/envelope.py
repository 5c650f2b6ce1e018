"""Stable-handling envelopes: convex polygons `A x ≤ b` in (β_r, r) inside a stable set (numpy).

A model-predictive controller takes the stable region as constraints, and those must be convex
and few. `inscribed(stable, axes, intervals, k)` finds, in one condition's labelled grid, a convex
polygon of at most `k` half-planes that lies inside the stable set, as large as it can:

- **guaranteed**: no grid point labelled otherwise than STABLE (DIVERGED, UNDECIDED, LIMIT_CYCLE)
  lies in the closed polygon; no boundary of a stable r-interval (`RegionSummary.intervals`, the
  atlas's `interval_lo`/`interval_hi`: placed by the separatrix where one was traced, else at the
  midpoint between a stable and an unstable point) lies in it, so where the polygon's slice of
  a grid column holds a grid point it lies inside that point's stable interval; nor does the
  midpoint between a stable and a non-stable neighbour along β_r (the same rule across the
  columns: no separatrix crossing is known there); and it lies in the analysis window (outside
  it nothing is known). `Envelope.violations` counts the grid points and boundary points inside.
- **not guaranteed**: what happens between grid points. A basin boundary that bulges into a
  grid cell without reaching a grid point, a crossing or a midpoint is not seen, so the polygon
  is as good as the grid (docs/model.md, "Stable-handling envelopes").

The algorithm, in the window scaled to the unit square (so that neither unit dominates): the
obstacles are the non-stable grid points, the boundary points above and points on the window's
sides half a grid step apart. K half-planes with fixed unit normals n_k (evenly spaced, rotated
by an offset) start as a tiny regular K-gon around a centre deep in the stable set (the stable
grid point farthest from every obstacle) and grow together, each offset b_k by 15 % of its
distance from the centre per round (a balloon: growing one at a time lets the first run to the
far window edge and pin the rest into a sliver), then each as far as it goes. An offset may grow
to just below the least n_k·o of the obstacles o that no other half-plane excludes, so every
step keeps the polygon free of obstacles and the area never falls. The best of several normal
offsets, and of regrowing from the mean of the best polygon's vertices, is kept; the normals are
then turned (±π/2K, ±π/4K, ±π/8K, every trial regrown) while that enlarges it; last, a homothety
about the centre (a subset: still free of obstacles) brings the slivers that pass between the
window points inside the window. It is a heuristic for the largest inscribed convex K-gon (the
exact problem is a non-convex, combinatorial one): for a disc, whose largest inscribed K-gon is
the regular one, (K/2π) sin(2π/K) of its area, it comes within a few per cent above that on a
64² grid (the half step allowed between columns), closer on finer grids (tests/test_envelope.py).
The obstacles used while growing are the non-stable points next to a stable one; the result is
checked against all of them, and any found inside is added and the growth run again.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

DEFAULT_K = 8
"""Half-planes of an envelope unless told otherwise."""

_OFFSETS = 4
"""Rotations of the evenly spaced normals tried (over one spacing 2π/K)."""
_GROWTH = 0.15
"""Growth of each offset per round, as a share of its distance from the centre."""
_STEP = 1 / 512
"""The least growth of an offset per round, in window units (the unit square)."""
_MARGIN = 1e-9
"""How far (window units) an offset stays below the obstacle that stops it."""


@dataclasses.dataclass(frozen=True)
class Envelope:
    """A convex polygon {x : A x ≤ b} in (β_r rad, r rad/s).

    - `A`: (m, 2) rows of unit norm in SI units (m ≤ K; none: `empty`); `b`: (m,), rad-ish: a row
      reads a₀ β_r + a₁ r ≤ b with a₀² + a₁² = 1.
    - `vertices`: (n, 2) counter-clockwise; `area`: rad·rad/s.
    - `stable_area`: the stable area within the window it was cut from (rad·rad/s; NaN: not
      known); `fraction` (a property): `area / stable_area`.
    """

    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray
    area: float
    stable_area: float = float("nan")

    @property
    def empty(self) -> bool:
        """No state lies in it (no stable grid point, or none off the window's edge)."""
        return self.vertices.shape[0] == 0

    @property
    def fraction(self) -> float:
        """Its area as a fraction of `stable_area` (0 for an empty one, NaN where not known)."""
        if self.empty:
            return 0.0
        return self.area / self.stable_area if self.stable_area > 0 else float("nan")

    def contains(self, beta_r, r):
        """Bool array (broadcast of `beta_r`, `r`): the state satisfies every row (closed), each
        evaluated as `A[i, 0] * beta_r + A[i, 1] * r <= b[i]` in float64 (the C export's
        operations, so its answers are these bit for bit)."""
        beta_r, r = np.broadcast_arrays(np.asarray(beta_r, float), np.asarray(r, float))
        inside = np.full(beta_r.shape, not self.empty)
        for (a0, a1), c in zip(self.A, self.b):
            inside &= a0 * beta_r + a1 * r <= c
        return inside

    def violations(self, labels, axes, intervals=None) -> int:
        """Grid points labelled otherwise than stable (`labels` (nβ, nr) < 0 or a bool stable
        mask False), interval boundaries (`intervals` (nβ, M, 2), NaN-padded; None: not checked)
        and the midpoints across the columns (`_row_crossings`) inside it."""
        stable = _stable(labels)
        beta_r, r = np.meshgrid(*axes, indexing="ij")
        bad = int(np.count_nonzero(self.contains(beta_r, r) & ~stable))
        ends = [_row_crossings(stable, axes)]
        if intervals is not None:
            ends.append(_crossings(intervals, axes))
        for e in ends:
            bad += int(np.count_nonzero(self.contains(e[:, 0], e[:, 1])))
        return bad

    def to_json(self) -> dict:
        """{"A": [[a0, a1], ...], "b": [...], "vertices": [[β_r, r], ...], "area", "stable_area"
        (None: not known), "fraction" (None: not known), "empty"}."""
        finite = lambda x: float(x) if math.isfinite(x) else None
        return {"A": self.A.tolist(), "b": self.b.tolist(), "vertices": self.vertices.tolist(),
                "area": float(self.area), "stable_area": finite(self.stable_area),
                "fraction": finite(self.fraction), "empty": self.empty}

    @classmethod
    def from_json(cls, d: dict) -> Envelope:
        """The `Envelope` of a `to_json` object."""
        stable = d.get("stable_area")
        return cls(A=np.asarray(d["A"], float).reshape(-1, 2), b=np.asarray(d["b"], float),
                   vertices=np.asarray(d["vertices"], float).reshape(-1, 2),
                   area=float(d["area"]), stable_area=float("nan") if stable is None else stable)


def from_rows(A, b, stable_area: float = float("nan")) -> Envelope:
    """The `Envelope` of rows `A x ≤ b` ((m, 2), (m,); rows scaled to unit norm here), its
    vertices and area computed; an unbounded set is refused (ValueError)."""
    A, b = np.asarray(A, float).reshape(-1, 2), np.asarray(b, float).reshape(-1)
    norm = np.hypot(A[:, 0], A[:, 1])
    if np.any(norm == 0) or A.shape[0] != b.shape[0]:
        raise ValueError(f"rows A {A.tolist()} and b {b.tolist()}: need nonzero rows, one b each")
    A, b = A / norm[:, None], b / norm
    vertices = polygon(A, b)
    return Envelope(A=A, b=b, vertices=vertices, area=polygon_area(vertices),
                    stable_area=stable_area)


EMPTY = Envelope(A=np.zeros((0, 2)), b=np.zeros(0), vertices=np.zeros((0, 2)), area=0.0)


# -- polygons --------------------------------------------------------------------------------------


def polygon(A, b, box: float = 1e6) -> np.ndarray:
    """Vertices (n, 2), counter-clockwise, of {x : A x ≤ b}: the square [−box, box]² clipped by
    each row (Sutherland–Hodgman), then, for precision, the polygon's bounding box (a little
    larger) clipped again; (0, 2) where empty. ValueError where a vertex lies on the first box
    (unbounded)."""
    pts = np.array([[-box, -box], [box, -box], [box, box], [-box, box]], float)
    for a, c in zip(A, b):
        pts = _clip(pts, a, c)
        if pts.shape[0] == 0:
            return pts
    if np.any(np.abs(pts) >= box * (1 - 1e-12)):
        raise ValueError(f"the rows A {np.round(A, 6).tolist()} ≤ b do not bound a polygon")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.01 * (hi - lo) + 1e-9 * (1 + np.abs(lo) + np.abs(hi))
    (x0, y0), (x1, y1) = lo - pad, hi + pad
    pts = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    for a, c in zip(A, b):
        pts = _clip(pts, a, c)
    return pts


def _clip(pts, a, c):
    """Convex polygon `pts` (n, 2) clipped to a·x ≤ c."""
    s = pts @ a - c
    out = []
    n = pts.shape[0]
    for i in range(n):
        j = (i + 1) % n
        if s[i] <= 0:
            out.append(pts[i])
        if (s[i] < 0 < s[j]) or (s[j] < 0 < s[i]):
            t = s[i] / (s[i] - s[j])
            out.append(pts[i] + t * (pts[j] - pts[i]))
    return np.asarray(out, float).reshape(-1, 2)


def polygon_area(vertices) -> float:
    """Area of a simple polygon (n, 2) by the shoelace formula (0 below three vertices)."""
    v = np.asarray(vertices, float)
    if v.shape[0] < 3:
        return 0.0
    x, y = v[:, 0], v[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


# -- the inscribed polygon -------------------------------------------------------------------------


def _stable(labels) -> np.ndarray:
    labels = np.asarray(labels)
    return labels if labels.dtype == bool else labels >= 0


def _crossings(intervals, axes) -> np.ndarray:
    """(n, 2) the interval ends (β_r, r) of `intervals` (nβ, M, 2) that are boundaries: not on the
    window's r edges, not NaN."""
    beta_r, r = (np.asarray(a, float) for a in axes)
    iv = np.asarray(intervals, float)
    bb = np.broadcast_to(beta_r[:, None, None], iv.shape)
    inner = np.isfinite(iv) & (iv > r[0]) & (iv < r[-1])
    return np.stack([bb[inner], iv[inner]], axis=-1)


def _row_crossings(stable, axes) -> np.ndarray:
    """(n, 2) the midpoints (β_r, r) between neighbours along β_r of which one is stable and the
    other not: the boundary across the columns."""
    beta_r, r = (np.asarray(a, float) for a in axes)
    i, j = np.nonzero(stable[:-1] != stable[1:])
    return np.stack([0.5 * (beta_r[i] + beta_r[i + 1]), r[j]], axis=-1)


def _boundary_points(stable) -> np.ndarray:
    """Bool (nβ, nr): the non-stable points with a stable point among their 8 neighbours."""
    pad = np.pad(stable, 1)
    near = np.zeros_like(stable)
    n0, n1 = stable.shape
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            near |= pad[1 + di:1 + di + n0, 1 + dj:1 + dj + n1]
    return near & ~stable


def _grow(obstacles, centres, angles) -> np.ndarray:
    """The offsets b (T, K) of T polygons, normals at `angles` (T, K), each grown from its centre
    (`centres` (T, 2)) among `obstacles` (n, 2) (the balloon of the module docstring, all T at
    once: a round moves each offset by a share of its distance from the centre)."""
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=-1)            # (T, K, 2)
    proj = np.einsum("nd,tkd->tnk", obstacles, normals)                      # (T, n, K)
    at = np.einsum("tkd,td->tk", normals, centres)                           # (T, K)
    near = np.sqrt(np.min(np.sum((obstacles[None] - centres[:, None]) ** 2, axis=-1), axis=1))
    b = at + 0.5 * near[:, None] * math.cos(math.pi / angles.shape[1])
    cap = at + 2.0                                              # beyond the window: redundant
    excluded = proj > b[:, None, :]
    count = excluded.sum(axis=-1)
    free, rounds = False, 0
    while True:
        moved = False
        for k in range(b.shape[1]):
            alone = (count - excluded[:, :, k]) == 0                # excluded by k only
            limit = np.min(np.where(alone, proj[:, :, k], np.inf), axis=1) - _MARGIN
            step = np.inf if free else np.maximum(_GROWTH * (b[:, k] - at[:, k]), _STEP)
            target = np.minimum(np.minimum(b[:, k] + step, limit), cap[:, k])
            grows = target > b[:, k]
            if grows.any():
                moved = True
                b[:, k] = np.where(grows, target, b[:, k])
                new = proj[:, :, k] > b[:, k, None]
                count += new.astype(count.dtype) - excluded[:, :, k]
                excluded[:, :, k] = new
        rounds += 1
        if free and (not moved or rounds > 50):
            return b
        if not moved or rounds > 200:
            free, rounds = True, 0


def _areas(angles, b) -> np.ndarray:
    """(T,) areas of the polygons of `angles`, `b` (T, K)."""
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    return np.array([polygon_area(polygon(n, c)) for n, c in zip(normals, b)])


def _search(obstacles, centre, k: int):
    """(angles, b, centre) of the best polygon grown from `centre`: over the normal offsets, a
    regrowth from its vertices' mean, each normal turned while that enlarges it (`_turned`), and
    fitted into the window (`_into_window`)."""
    phases = np.arange(_OFFSETS) * (2 * np.pi / k / _OFFSETS)
    angles = 2 * np.pi * np.arange(k) / k + phases[:, None]
    keep = centre  # a stable grid point: every polygon tried must hold it
    b = _grow(obstacles, np.repeat(centre[None], _OFFSETS, axis=0), angles)
    areas = _areas(angles, b)
    best = int(np.argmax(areas))
    angles, b, area = angles[best], b[best], areas[best]
    mean = polygon(np.stack([np.cos(angles), np.sin(angles)], axis=-1), b).mean(axis=0)
    b2 = _grow(obstacles, mean[None], angles[None])[0]
    if _areas(angles[None], b2[None])[0] > area and _holds(angles[None], b2[None], keep)[0]:
        centre, b, area = mean, b2, _areas(angles[None], b2[None])[0]
    angles, b = _turned(obstacles, centre, angles, b, area, keep)
    fitted = _into_window(angles, b, centre)
    if not _holds(angles[None], fitted[None], keep)[0]:  # shrunk past the stable point: about it
        fitted = _into_window(angles, b, keep)
    return angles, fitted, centre


def _holds(angles, b, point) -> np.ndarray:
    """Bool (T,): whether each of T polygons (normals at `angles` (T, K), offsets `b`) holds
    `point` (2,), window units."""
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    return np.all(normals @ point <= b, axis=-1)


def _turned(obstacles, centre, angles, b, area, keep):
    """(angles, b) after turning normals by ±π/2K, then ±π/4K, ±π/8K: at each turn every normal
    either way (all regrown at once), the best taken while it enlarges the polygon and holds the
    point `keep` (a gap of π or more between normals, an unbounded polygon, is not tried)."""
    k = len(angles)
    for turn in np.pi / k / np.array([2, 4, 8]):
        for _ in range(k):
            trials = []
            for i in range(k):
                for sign in (1, -1):
                    trial = angles.copy()
                    trial[i] += sign * turn
                    order = np.sort(trial % (2 * np.pi))
                    if np.max(np.diff(np.r_[order, order[0] + 2 * np.pi])) < np.pi - 1e-6:
                        trials.append(trial)
            trials = np.asarray(trials)
            bt = _grow(obstacles, np.repeat(centre[None], len(trials), axis=0), trials)
            at = np.where(_holds(trials, bt, keep), _areas(trials, bt), -np.inf)
            best = int(np.argmax(at))
            if at[best] <= area * (1 + 1e-9):
                break
            angles, b, area = trials[best], bt[best], at[best]
    return angles, b


def _into_window(angles, b, centre) -> np.ndarray:
    """The offsets `b` of the polygon shrunk about `centre` (a homothety: a subset, so still free
    of obstacles) just enough to lie in the unit square (the window points keep it within a
    sliver of it)."""
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    base = normals @ centre

    def fits(t):
        v = polygon(normals, base + t * (b - base))
        return np.all((v >= 0) & (v <= 1))

    if fits(1.0):
        return b
    lo, hi = 0.0, 1.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return base + lo * (b - base)


def inscribed(labels, axes, intervals=None, k: int = DEFAULT_K,
              stable_area: float | None = None) -> Envelope:
    """The stable-handling envelope of one condition (see the module docstring).

    **Arguments:**
    - `labels`: (nβ, nr) grid labels (stable where ≥ 0) or a bool stable mask.
    - `axes`: (β_r values (nβ,) rad, r values (nr,) rad/s) of the grid.
    - `intervals`: (nβ, M, 2) the stable r-intervals of each column (NaN-padded), whose inner ends
      the polygon must not contain; None: the grid points and the midpoints across the columns
      only.
    - `k`: at most this many half-planes (≥ 3).
    - `stable_area`: the stable area within the window (rad·rad/s) the fraction is of; default:
      the stable grid points' count times the cell area.

    **Returns:** an `Envelope` (`EMPTY`, with that stable area, where no grid point is stable, or
    every stable one lies on the window's edge: no polygon of positive area fits in the window).
    """
    if int(k) != k or k < 3:
        raise ValueError(f"k = {k!r}: an envelope needs at least 3 half-planes (an integer)")
    stable = _stable(labels)
    beta_r, r = (np.asarray(a, float) for a in axes)
    if stable.shape != (beta_r.size, r.size):
        raise ValueError(f"labels of shape {stable.shape} do not match the axes "
                         f"({beta_r.size}, {r.size})")
    span = np.array([beta_r[-1] - beta_r[0], r[-1] - r[0]])
    lo = np.array([beta_r[0], r[0]])
    if stable_area is None:
        stable_area = float(stable.sum() * (span[0] / (beta_r.size - 1)) * (span[1] / (r.size - 1)))
    if not stable.any():
        return dataclasses.replace(EMPTY, stable_area=float(stable_area))
    u, v = (beta_r - lo[0]) / span[0], (r - lo[1]) / span[1]
    uu, vv = np.meshgrid(u, v, indexing="ij")
    grid = np.stack([uu, vv], axis=-1)
    ends = [_row_crossings(stable, axes)] + ([] if intervals is None else [_crossings(intervals, axes)])
    ends = (np.concatenate(ends) - lo) / span
    obstacles = np.concatenate([grid[_boundary_points(stable)], ends, _ring(u.size, v.size)])
    while True:
        centre, clearance = _centre(grid, stable, obstacles)
        if clearance <= 0:        # every stable point on the window's edge: no polygon fits
            return dataclasses.replace(EMPTY, stable_area=float(stable_area))
        angles, b, _ = _search(obstacles, centre, int(k))
        normals = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
        inside = np.all(grid @ normals.T <= b, axis=-1) & ~stable
        if not inside.any():
            break
        obstacles = np.concatenate([obstacles, grid[inside]])      # a point the growth missed
    # to SI: n·((x − lo)/span) ≤ b  ⇔  (n/span)·x ≤ b + n·(lo/span)
    A = normals / span
    c = b + normals @ (lo / span)
    norm = np.hypot(A[:, 0], A[:, 1])
    A, c = A / norm[:, None], c / norm
    vertices = polygon(A, c)
    used = _active(A, c, vertices, span)
    envelope = Envelope(A=A[used], b=c[used], vertices=vertices, area=polygon_area(vertices),
                        stable_area=float(stable_area))
    if envelope.violations(stable, (beta_r, r), intervals):
        raise AssertionError("the envelope holds a non-stable point after conversion to SI")
    return envelope


def of_region(region, k: int = DEFAULT_K):
    """`inscribed` of each condition of a `Region` (its labels, column intervals and area): an
    `Envelope` for one condition, an object array of the batch's shape for a batch. ValueError for
    a region without labels (method "separatrix")."""
    if region.labels is None:
        raise ValueError("the region has no grid labels (method 'separatrix'): an envelope needs them")
    labels, s = np.asarray(region.labels), region.summary
    intervals, area = np.asarray(s.intervals), np.asarray(s.area)
    axes = tuple(np.asarray(a, float) for a in region.grid.axes())
    batch = labels.shape[:-2]
    out = np.empty(batch, object)
    for i in np.ndindex(batch):
        out[i] = inscribed(labels[i], axes, intervals[i], k, float(area[i]))
    return out[()] if batch == () else out


def _active(A, b, vertices, span) -> np.ndarray:
    """Bool (m,): the rows that hold an edge of the polygon (the others are redundant)."""
    scale = float(np.hypot(*span)) * 1e-9
    on = np.abs(vertices @ A.T - b) <= scale                            # (n, m)
    return on.sum(axis=0) >= 2


def _ring(nb: int, nr: int) -> np.ndarray:
    """Points on the unit square's sides, half a grid step apart, that the polygon must exclude:
    they keep it in the window (to within a sliver, which `_into_window` removes)."""
    t = lambda n: np.linspace(0.0, 1.0, 2 * n - 1)
    side_b, side_r = t(nb), t(nr)
    return np.concatenate([np.stack([side_b, 0 * side_b], -1), np.stack([side_b, 1 + 0 * side_b], -1),
                           np.stack([0 * side_r, side_r], -1), np.stack([1 + 0 * side_r, side_r], -1)])


def _centre(grid, stable, obstacles) -> tuple[np.ndarray, float]:
    """(the stable grid point (window units) farthest from every obstacle and the window edge,
    that distance)."""
    pts = grid[stable]
    edge = np.minimum(np.minimum(pts[:, 0], 1 - pts[:, 0]), np.minimum(pts[:, 1], 1 - pts[:, 1]))
    far = edge.copy()
    for start in range(0, obstacles.shape[0], 512):
        o = obstacles[start:start + 512]
        dist = np.sqrt(np.min(np.sum((pts[:, None, :] - o[None]) ** 2, axis=-1), axis=1))
        far = np.minimum(far, dist)
    best = int(np.argmax(far))
    return pts[best], float(far[best])
