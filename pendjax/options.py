"""Option objects of the analyses: what a kernel needs besides the model and the condition.

Each is an `eqx.Module`. Numeric fields (steps, tolerances, the window, the escape factors) are
pytree leaves, traced inside `jit`, so changing them never recompiles; fields that shape the
compiled program (array sizes, loop counts, the method, the math namespace) are `static`. Every
kernel takes one of these as its third argument, `kernel(model, cond, options)`.

`RegionOptions` is nested by the program that reads each part: `PrepareOptions` (the prepare
program), `QueueOptions` (the work queue's program), `LabelOptions` (the labeller on the host),
`SummaryOptions` (the summary program), beside what they share (the window, the grid, method,
precision, escape factors). A program takes only its part: `RegionOptions.preparation()` is the
prepare program's input (`Preparation`), `passes()` the queue program's (`QueuePass`),
`summarising()` the summary program's (`Summarising`), each built from whole parts and the
window, so a field added to a part reaches its program, and its cache key, with no list to
extend; no program takes the whole `RegionOptions`.
"""

from __future__ import annotations

import dataclasses
import math as _math

import equinox as eqx
import jax.numpy as jnp

from ._validate import check, is_traced
from .fastmath import EXACT, FAST, MathOps
from .grid import StateGrid, Window, escape_box

PRECISIONS = ("mixed", "float64", "float32")
"""Modes of the grid integration: "mixed" (float32 with the polynomial functions `fastmath.FAST`,
then every point whose label the lower precision could have changed re-integrated in float64 with
the library functions, so the labels are the float64 ones), "float64" (float64 and the library
functions throughout) and "float32" (float32 and the polynomial functions, no re-check)."""

METHODS = ("refine", "grid", "separatrix", "both")
"""Region methods: coarse-to-fine labels (`region.refine`); brute-force RK4 labels of every grid
point (the reference); the saddles' stable manifolds only; coarse-to-fine labels and the
manifolds, which also steer the refinement and cross-check the labels."""


def _positive(owner, name, value):
    check(owner, name, value, lambda a: a > 0, "> 0")


def _count(owner, name, value, minimum=1):
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{owner}.{name} must be an integer >= {minimum}, got {value!r}")


def _concrete(*values) -> bool:
    """True unless a value is traced (validation is skipped for traced fields; a string or a
    boolean is concrete, so the checks refuse it)."""
    return not is_traced(*values)


class EquilibriumOptions(eqx.Module):
    """Options of the equilibrium search (`pendjax.equilibria`).

    - `window`: the `Window` searched ((β_r lo, hi) rad, (r lo, hi) rad/s).
    - `scan`: samples of the β_r window searched for sign changes of ṙ along the equilibrium
      curve; each bracket is one start (static).
    - `max_points`: slots K of the result (static).
    - `iters`: bisection iterations per bracket before the Newton polish (static).
    """

    window: Window = Window()
    scan: int = eqx.field(static=True, default=256)
    max_points: int = eqx.field(static=True, default=8)
    iters: int = eqx.field(static=True, default=48)

    def __check_init__(self):
        _count("EquilibriumOptions", "scan", self.scan, 2)
        _count("EquilibriumOptions", "max_points", self.max_points)
        _count("EquilibriumOptions", "iters", self.iters)


class ContinuationOptions(eqx.Module):
    """Options of the primary-branch continuation in δ (`pendjax.critical`).

    - `window`: a branch leaving this `Window` ends with NO_FOLD.
    - `side`: +1 follows δ > 0 (δ_c positive), −1 follows δ < 0.
    - `delta_max`: |δ| where the search ends with NO_FOLD, rad.
    - `h_max`: largest arclength step in (rad, rad/s, rad).
    - `max_steps`: continuation steps (static).
    """

    window: Window = Window()
    side: float = 1.0
    delta_max: float = 0.35
    h_max: float = 0.02
    max_steps: int = eqx.field(static=True, default=600)

    def __check_init__(self):
        if _concrete(self.side) and self.side not in (1, -1):
            raise ValueError(f"ContinuationOptions.side must be +1 or -1, got {self.side!r}")
        if _concrete(self.delta_max):
            _positive("ContinuationOptions", "delta_max", self.delta_max)
        if _concrete(self.h_max):
            _positive("ContinuationOptions", "h_max", self.h_max)
        _count("ContinuationOptions", "max_steps", self.max_steps)


class SeparatrixOptions(eqx.Module):
    """Options of the separatrix tracing (stable manifolds of the saddles).

    - `steps`, `h`: number and length (window units) of the arclength RK4 steps (static).
    - `eps`: start offset from the saddle along its stable eigenvector, window units.
    - `max_saddles`: how many saddles are traced, the first ones by slot (static).
    """

    steps: int = eqx.field(static=True, default=512)
    h: float = eqx.field(static=True, default=1.0 / 128)
    eps: float = 1e-4
    max_saddles: int = eqx.field(static=True, default=4)

    def __check_init__(self):
        _count("SeparatrixOptions", "steps", self.steps)
        _positive("SeparatrixOptions", "h", self.h)
        if _concrete(self.eps):
            _positive("SeparatrixOptions", "eps", self.eps)
        _count("SeparatrixOptions", "max_saddles", self.max_saddles)


class PrepareOptions(eqx.Module):
    """Options of the prepare program (`pendjax.region.prepare`): equilibria, certificates, the
    horizon and the separatrices of each condition.

    - `dt`: largest RK4 step, s (smaller where the fastest eigenvalue asks for it: dt ≤ 0.5/|λ|).
    - `horizon`: (k, t_min, t_max): each condition integrates for T = clip(k/λ_slow, t_min,
      t_max) s, λ_slow the smallest |Re λ| of its stable equilibria and saddles.
    - `cert_radius`: largest extent of a certified Lyapunov set, fraction of the window width.
    - `eq_scan`: β_r samples of the equilibrium search over the escape box (static).
    - `separatrix`: `SeparatrixOptions` (methods "separatrix" and "both").
    """

    dt: float = 0.05
    horizon: tuple = (20.0, 5.0, 60.0)
    cert_radius: float = 0.1
    eq_scan: int = eqx.field(static=True, default=512)
    separatrix: SeparatrixOptions = SeparatrixOptions()

    def __check_init__(self):
        own = "PrepareOptions"
        if _concrete(self.dt):
            _positive(own, "dt", self.dt)
        if _concrete(*self.horizon):
            if len(self.horizon) != 3:
                raise ValueError(f"{own}.horizon must be (k, t_min, t_max), got {self.horizon!r}")
            k, t0, t1 = self.horizon
            for name, v in (("horizon.k", k), ("horizon.t_min", t0), ("horizon.t_max", t1)):
                _positive(own, name, v)
            if t1 < t0:
                raise ValueError(f"{own}.horizon: t_max ({t1!r}) must be >= t_min ({t0!r})")
        if _concrete(self.cert_radius):
            _positive(own, "cert_radius", self.cert_radius)
        _count(own, "eq_scan", self.eq_scan)


class QueueOptions(eqx.Module):
    """Options of the work queue's compiled program (`pendjax.region.queue`).

    - `lanes`, `steps_per_iter`: lanes per device, RK4 steps between checks (static).
    - `group`: lanes stepped together; only the groups holding a live job are stepped, so a
      queue running out of work costs what is left of it (static).
    - `margin`: a decided job is noted MARGINAL when it was decided within this fraction of a
      decision threshold: the certified level, the escape box (of its width) or the horizon
      (the last check); under "mixed" such a float32 label is re-checked.
    """

    lanes: int = eqx.field(static=True, default=1024)
    steps_per_iter: int = eqx.field(static=True, default=8)
    group: int = eqx.field(static=True, default=64)
    margin: float = 1e-3

    def __check_init__(self):
        if _concrete(self.margin):
            _positive("QueueOptions", "margin", self.margin)
        for name in ("lanes", "steps_per_iter", "group"):
            _count("QueueOptions", name, getattr(self, name))


class LabelOptions(eqx.Module):
    """Options of the labeller (`pendjax.region.engine.label_grid`, on the host): how it feeds
    the queue. All static; no compiled program reads them except as the sizes they set.

    - `coarse`: method "refine": the first level's stride S is the largest power of two that
      leaves at least `coarse` cells along the shorter axis (between `coarse` and 2·`coarse`),
      so S grows with the grid.
    - `guard`: points within `guard` cells of a label change are always integrated (filled
      points there are integrated; under "mixed", float32 labels there are re-checked; ≥ 1).
    - `extend`: a point still undecided at its condition's horizon T is integrated on, up to
      `extend`·T (the cap; the default 64 makes it at most 64 × 60 s); only then is it
      UNDECIDED (1: stop at T).
    - `point_jobs`: listed grid points per queue call of the refinement and the re-checks.
    - `max_jobs`: grid points per compiled chunk of the brute-force method (bounds memory).
    """

    coarse: int = eqx.field(static=True, default=4)
    guard: int = eqx.field(static=True, default=1)
    extend: int = eqx.field(static=True, default=64)
    point_jobs: int = eqx.field(static=True, default=1 << 16)
    max_jobs: int = eqx.field(static=True, default=1 << 24)

    def __check_init__(self):
        for name in ("coarse", "guard", "extend", "point_jobs", "max_jobs"):
            _count("LabelOptions", name, getattr(self, name))


class SummaryOptions(eqx.Module):
    """Options of the summary program (`pendjax.region.summary.summarise_one`).

    - `max_intervals`: stable r-intervals kept per β_r column in `Region.summary.intervals`
      (static).
    """

    max_intervals: int = eqx.field(static=True, default=4)

    def __check_init__(self):
        _count("SummaryOptions", "max_intervals", self.max_intervals)


_PARTS = {"prepare": PrepareOptions, "queue": QueueOptions, "label": LabelOptions,
          "summary": SummaryOptions}
"""The parts of `RegionOptions`, by field name: a flat keyword goes to the part that has it."""


def _with_flat(parts: dict, flat: dict) -> dict:
    """`parts` (name → option object or None: the default) with each flat keyword of `flat`
    applied to the part that has a field of its name; an unknown keyword is a TypeError."""
    out = {}
    for name, cls in _PARTS.items():
        part = cls() if parts[name] is None else parts[name]
        mine = {f.name for f in dataclasses.fields(cls)} & flat.keys()
        out[name] = dataclasses.replace(part, **{k: flat.pop(k) for k in mine}) if mine else part
    if flat:
        raise TypeError(f"RegionOptions got unknown option(s) {', '.join(sorted(flat))}; the "
                        f"options are {', '.join(RegionOptions.option_names())}")
    return out


def _window_and_grid(window, grid) -> tuple[Window, StateGrid]:
    """The (window, grid) of `RegionOptions`: either given alone sets the other (a window alone
    gets the default 256 × 256 resolution); given both, they must span the same window."""
    grid = None if grid is None else StateGrid.make(grid)
    if window is None:
        grid = StateGrid() if grid is None else grid
        return grid.window, grid
    if isinstance(window, StateGrid):
        raise TypeError(f"RegionOptions.window must be a Window ((β_r lo, hi), (r lo, hi)), got "
                        f"the StateGrid {window!r}; pass it as grid=")
    window = Window.make(window)
    if grid is None:
        return window, _on_window(StateGrid(), window)
    if grid.window != window:
        raise ValueError(f"RegionOptions: the grid spans {grid.window!r}, not the window "
                         f"{window!r}; give one of them, or both alike")
    return window, grid


def _on_window(grid: StateGrid, window: Window) -> StateGrid:
    """`grid`'s resolution over `window`."""
    (nb, nr) = grid.shape
    return StateGrid((*window.beta_r, nb), (*window.r, nr))


class QueuePass(eqx.Module):
    """One kind of pass of the work queue: all that its compiled program reads besides the jobs
    (`RegionOptions.passes`).

    - `queue`: the `QueueOptions`.
    - `escape`: the escape factors (β_r, r) of the window (`RegionOptions.escape`).
    - `precision`: "float32" or "float64" (static): the dtype of the integration.
    - `math`: the `MathOps` of the field (static).
    """

    queue: QueueOptions
    escape: tuple
    precision: str = eqx.field(static=True)
    math: MathOps = eqx.field(static=True)


class Preparation(eqx.Module):
    """All that the prepare program of one condition reads besides the model and the condition
    (`RegionOptions.preparation`).

    - `window`: the analysis `Window` (static, `RegionOptions.window`).
    - `escape`: the escape factors (β_r, r): equilibria are searched over the escape box, and a
      separatrix leaving it stops.
    - `prepare`: the `PrepareOptions`.
    - `separatrices`: whether the saddles' stable manifolds are traced (static).
    """

    window: Window = eqx.field(static=True)
    escape: tuple
    prepare: PrepareOptions
    separatrices: bool = eqx.field(static=True)

    @property
    def escape_window(self) -> Window:
        """The escape box of `window` (traced when `escape` is)."""
        return escape_box(self.window, self.escape, xp=jnp)

    def equilibrium_options(self) -> EquilibriumOptions:
        """The equilibrium search over the escape box (where stable points are looked for)."""
        return EquilibriumOptions(window=self.escape_window, scan=self.prepare.eq_scan)


class Summarising(eqx.Module):
    """All that the summary program reads besides the labels and the prepared conditions
    (`RegionOptions.summarising`): the `StateGrid` `grid` (static) and the `SummaryOptions`
    `summary`."""

    grid: StateGrid = eqx.field(static=True)
    summary: SummaryOptions


class RegionOptions(eqx.Module):
    """Options of a stable-region computation (`pendjax.stable_region`, `classify_states`),
    nested by the program that reads them.

    - `window`: the analysis `Window` (static; default the grid's). The prepare program and
      `classify_states` read only it, not the grid.
    - `grid`: the `StateGrid` over `window` (static; default 256 × 256 over the window). Given
      alone, either of `window` and `grid` sets the other; given both, they must agree;
      `replace(window=...)` keeps the grid's resolution, `replace(grid=...)` takes its window.
    - `method`: one of `METHODS` (static; default "refine").
    - `precision`: one of `PRECISIONS` (static; default "mixed"): how the grid is integrated.
      "float64" means the table dtype (float32 when JAX runs without x64, and then "mixed"
      re-checks in float32 with the library functions). Equilibria and certificates are always
      float64 when x64 is enabled.
    - `math`: a `MathOps` namespace overriding the one the first (working) pass of `precision`
      implies (static); the re-check of "mixed" always uses the library functions.
    - `escape`: factors by which the window is enlarged (β_r, r) to the escape box (read by the
      prepare program and the queue).
    - `prepare`: `PrepareOptions` (step, horizon, certificates, equilibrium scan, separatrices).
    - `queue`: `QueueOptions` (lanes, steps per check, groups, margin).
    - `label`: `LabelOptions` (refinement stride, guard, horizon extension, queue call sizes);
      `refine=` is another spelling of the keyword, and `refine` of the attribute.
    - `summary`: `SummaryOptions` (intervals kept per column).

    Each part's fields may also be given flat, as keywords of `RegionOptions` and of `replace`
    (`RegionOptions(dt=0.02, extend=1)` is `RegionOptions(prepare=PrepareOptions(dt=0.02),
    label=LabelOptions(extend=1))`); a flat keyword applies to the part given beside it, or to
    the part's default.
    """

    window: Window = eqx.field(static=True)
    grid: StateGrid = eqx.field(static=True)
    method: str = eqx.field(static=True)
    precision: str = eqx.field(static=True)
    math: MathOps | None = eqx.field(static=True)
    escape: tuple
    prepare: PrepareOptions
    queue: QueueOptions
    label: LabelOptions
    summary: SummaryOptions

    def __init__(self, window: Window | None = None, grid: StateGrid | None = None,
                 method: str = "refine", precision: str = "mixed", math: MathOps | None = None,
                 escape: tuple = (2.0, 3.0), prepare: PrepareOptions | None = None,
                 queue: QueueOptions | None = None, label: LabelOptions | None = None,
                 summary: SummaryOptions | None = None, *, refine: LabelOptions | None = None,
                 **flat):
        if refine is not None:
            if label is not None:
                raise TypeError("RegionOptions got both label= and refine= (two spellings of "
                                "the LabelOptions part); give one")
            label = refine
        self.window, self.grid = _window_and_grid(window, grid)
        self.method, self.precision, self.math, self.escape = method, precision, math, escape
        parts = _with_flat({"prepare": prepare, "queue": queue, "label": label,
                            "summary": summary}, flat)
        self.prepare, self.queue = parts["prepare"], parts["queue"]
        self.label, self.summary = parts["label"], parts["summary"]

    def __check_init__(self):
        own = "RegionOptions"
        if self.method not in METHODS:
            raise ValueError(f"{own}.method must be one of {METHODS}, got {self.method!r}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"{own}.precision must be one of {PRECISIONS}, got {self.precision!r}")
        if self.math is not None and not isinstance(self.math, MathOps):
            raise TypeError(f"{own}.math must be a fastmath.MathOps namespace, got {self.math!r}")
        if _concrete(*self.escape):
            if len(self.escape) != 2 or not all(_math.isfinite(e) and e > 1 for e in self.escape):
                raise ValueError(f"{own}.escape must be two factors > 1 (the box must contain the "
                                 f"window), got {self.escape!r}")
        for name, cls in _PARTS.items():
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"{own}.{name} must be a {cls.__name__}, got "
                                f"{getattr(self, name)!r}")

    @staticmethod
    def option_names() -> tuple[str, ...]:
        """Every keyword `RegionOptions` takes: its fields, `refine` and, flat, its parts'
        fields."""
        parts = (f.name for cls in _PARTS.values() for f in dataclasses.fields(cls))
        return (*(f.name for f in dataclasses.fields(RegionOptions)), "refine", *parts)

    @property
    def refine(self) -> LabelOptions:
        """The `LabelOptions` part (`label`), by the name the refinement reads it under."""
        return self.label

    @property
    def integration_math(self) -> MathOps:
        """The `MathOps` of the first (working) pass of the grid integration."""
        if self.math is not None:
            return self.math
        return EXACT if self.precision == "float64" else FAST

    def passes(self) -> tuple[QueuePass, QueuePass]:
        """(working, certifying) `QueuePass`es. Under "mixed" the first labels the grid in
        float32 with `integration_math` and the second re-checks in float64 with the library
        functions; under "float32" or "float64" both are the same."""
        working = QueuePass(queue=self.queue, escape=self.escape,
                            precision="float32" if self.precision == "mixed" else self.precision,
                            math=self.integration_math)
        if self.precision != "mixed":
            return working, working
        return working, QueuePass(queue=self.queue, escape=self.escape, precision="float64",
                                  math=EXACT)

    def preparation(self, separatrices: bool | None = None) -> Preparation:
        """The `Preparation` of these options: `window`, `escape`, `prepare` and `separatrices`
        (default: whether `method` traces them)."""
        if separatrices is None:
            separatrices = self.method in ("separatrix", "both")
        return Preparation(window=self.window, escape=self.escape, prepare=self.prepare,
                           separatrices=separatrices)

    def summarising(self) -> Summarising:
        """The `Summarising` of these options: `grid` and `summary`."""
        return Summarising(grid=self.grid, summary=self.summary)

    def replace(self, **changes) -> RegionOptions:
        """A copy with `changes` applied (fields, or parts' fields given flat; validated again).
        A new `window` keeps the grid's resolution; a new `grid` brings its window."""
        if "refine" in changes:
            changes["label"] = changes.pop("refine")
        if "window" in changes and "grid" not in changes:
            changes["grid"] = _on_window(self.grid, Window.make(changes["window"]))
        elif "grid" in changes and "window" not in changes:
            changes["window"] = None
        return dataclasses.replace(self, **changes)
