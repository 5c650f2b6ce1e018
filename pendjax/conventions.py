"""The vocabulary of pendjax: the condition and state axes, and every result code.

Each axis is an `Axis` (name, symbol, unit, long name, valid range) and each code an `enum.IntEnum`;
special codes are negative and distinct (−1 means DIVERGED and nothing else), so a code never
means two things in one array or file. Every other module (the `Condition`, the atlas spec, the
file format, the CLI, the plots) reads them from here. Imports only numpy, never JAX, so the
numpy-only atlas readers can use it. Conventions: docs/model.md.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from types import MappingProxyType

import numpy as np

# -- axes ------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Axis:
    """A named quantity with its unit and valid range.

    - `name`: keyword and variable name (`delta`); `symbol`: the paper's symbol (`δ`).
    - `units`: SI unit as CF writes it ("rad", "m/s", "1" for fractions); `long_name`: a phrase
      with the sign convention.
    - `lo`, `hi`: range; `closed`: whether (lo, hi) themselves are allowed.
    """

    name: str
    symbol: str
    units: str
    long_name: str
    lo: float = -math.inf
    hi: float = math.inf
    closed: tuple[bool, bool] = (False, False)

    @property
    def allowed(self) -> str:
        """The valid range in words, e.g. "in (-1.571, 1.571) rad" or "> 0 m/s"."""
        unit = "" if self.units == "1" else f" {self.units}"
        if math.isinf(self.lo) and math.isinf(self.hi):
            return f"finite{unit}"
        if math.isinf(self.hi):
            return f"{'>=' if self.closed[0] else '>'} {self.lo:g}{unit}"
        if math.isinf(self.lo):
            return f"{'<=' if self.closed[1] else '<'} {self.hi:g}{unit}"
        left, right = "[" if self.closed[0] else "(", "]" if self.closed[1] else ")"
        return f"in {left}{self.lo:.4g}, {self.hi:.4g}{right}{unit}"

    def contains(self, values) -> np.ndarray:
        """Elementwise truth of "finite and inside the range" (NaN and ±inf: False)."""
        a = np.asarray(values, dtype=float)
        lo = (a >= self.lo) if self.closed[0] else (a > self.lo)
        hi = (a <= self.hi) if self.closed[1] else (a < self.hi)
        return np.isfinite(a) & lo & hi

    @property
    def label(self) -> str:
        """Plot label `symbol [unit]`."""
        return f"{self.symbol} [{self.units}]"


DELTA = Axis("delta", "δ", "rad", "front steering angle (> 0 to the left)", -math.pi / 2,
             math.pi / 2)
VX = Axis("vx", "v_x", "m/s", "forward speed", 0.1, 1000.0, (True, True))
"""Forward speed, physical range [0.1, 1000] m/s: near 0 the (β_r, r) model's 1/v_x terms grow
without bound (and overflow), and no car runs above it (the other parameters' ranges:
`pendjax._validate.PHYSICAL_BOUNDS`)."""
SLIP_F = Axis("slip_f", "s_f", "1", "front slip ratio (> 0 traction, < 0 braking, -1 locked)",
              -1.0, 1.0, (True, True))
SLIP_R = Axis("slip_r", "s_r", "1", "rear slip ratio (> 0 traction, < 0 braking, -1 locked)",
              -1.0, 1.0, (True, True))
LOAD_SHIFT = Axis("load_shift", "ΔF", "1",
                  "longitudinal load shift, fraction of the weight moved onto the rear axle "
                  "(< 0 braking)", -1.0, 1.0)
BETA_R = Axis("beta_r", "β_r", "rad", "rear-axle side slip angle", -math.pi / 2, math.pi / 2)
R = Axis("r", "r", "rad/s", "yaw rate (> 0 counter-clockwise)")

CONDITION_AXES: tuple[Axis, ...] = (DELTA, VX, SLIP_F, SLIP_R, LOAD_SHIFT)
"""The frozen inputs of the (β_r, r) model, in the order of `Condition` and of stored dimensions."""
CONDITION_NAMES: tuple[str, ...] = tuple(a.name for a in CONDITION_AXES)
STATE_AXES: tuple[Axis, ...] = (BETA_R, R)
AXES = MappingProxyType({a.name: a for a in CONDITION_AXES + STATE_AXES})
"""Axis name → `Axis`, conditions and states."""

NOMINAL = MappingProxyType({"delta": 0.0, "vx": 25.0, "slip_f": 0.0, "slip_r": 0.0,
                            "load_shift": 0.0})
"""The paper's nominal point (Fig. 6): δ = 0, v_x = 25 m/s, no slip, no load shift."""

DEFAULT_WINDOW = ((-0.5, 0.5), (-1.5, 1.5))
"""The analysis window ((β_r lo, hi) rad, (r lo, hi) rad/s), docs/model.md §5."""

BETA_LIMIT = 1.5
"""|β_r| cap of every escape box, rad (keeps tan β_r finite)."""


TIRES = "tires"
"""The prefix of the tire fields' parameter paths (`tires.front.mu` names a model's `front.mu`;
`pendjax.parampath`)."""


def canonical_path(path: str) -> str:
    """The stored spelling of a model parameter path: `front.X`/`rear.X` as `tires.front.X`/
    `tires.rear.X`; any other path unchanged (`pendjax.parampath.canonical`)."""
    head = path.split(".", 1)[0]
    return f"{TIRES}.{path}" if head in ("front", "rear") else path


def load_shift_limits(lf, lr):
    """(lo, hi) of the load shift ΔF a vehicle accepts: (−l_f/l, l_r/l), the shifts that would
    unload the rear or the front axle completely (open bounds; arrays broadcast)."""
    length = lf + lr
    return -lf / length, lr / length


def load_shift_allowed(lo: float, hi: float) -> str:
    """The words of an error for a load shift outside (`lo`, `hi`) (`load_shift_limits`)."""
    return f"in ({lo:.4g}, {hi:.4g}) for this vehicle (it may not unload an axle completely)"


# -- codes -----------------------------------------------------------------------------------------

NO_SLOT = -4
"""A slot-valued field with no slot: an empty equilibrium slot's kind, no primary equilibrium,
an unused separatrix entry."""


class Outcome(enum.IntEnum):
    """What the integration of one initial state found, besides converging to the stable
    equilibrium of slot k ≥ 0 (grid labels hold k or one of these)."""

    DIVERGED = -1
    """The trajectory left the escape box."""
    UNDECIDED = -2
    """Neither converged nor diverged within the horizon (counted, never merged)."""
    NOT_COMPUTED = -3
    """No result yet (the fill value of stored label grids)."""
    LIMIT_CYCLE = -6
    """Neither converged nor diverged, and found on a closed orbit: the return map of a Poincaré
    section, the period and the amplitude agree over successive turns (`pendjax.region.cycles`)."""


class UndecidedReason(enum.IntEnum):
    """Why a state is still UNDECIDED at the end of its last horizon, read from where its
    trajectory stopped (window-scaled distances; `pendjax.region.queue`)."""

    SADDLE = 1
    """It stopped near a saddle: it follows a stable manifold (the boundary of the region)."""
    SLOW = 2
    """It stopped near a stable equilibrium outside its certified set, is still approaching one,
    or creeps (less than a window width per horizon): a slow manifold, e.g. a weakly damped focus
    or a saddle-node's ghost."""
    CYCLE = 3
    """It is still moving, away from every saddle and not towards a stable equilibrium, and was
    not found on a closed orbit (a state that is gets `Outcome.LIMIT_CYCLE`): a long excursion, or
    a cycle that did not close to the tolerances within the extended horizon."""


class Label(enum.IntEnum):
    """The stability label of a state at its condition (docs/model.md §5)."""

    STABLE = 0
    """The state lies in the stable region."""
    UNSTABLE_REGION_EXISTS = 1
    """Outside the stable region, while a stable equilibrium exists."""
    NO_STABLE_REGION = 2
    """No stable equilibrium exists at the condition."""
    UNDECIDED = int(Outcome.UNDECIDED)
    """No verdict: the integration did not decide, the stored data a lookup relies on did not, or
    (`classify_states`) the field overflowed at the condition."""
    INVALID = -5
    """No answer for this input: NaN, or (lookup with `out_of_range="nan"`) outside the atlas."""
    LIMIT_CYCLE = int(Outcome.LIMIT_CYCLE)
    """Outside the stable region, while a stable equilibrium exists, on bounded motion that does
    not converge: its trajectory stays in the escape box, never enters a certified set and was
    found on a closed orbit (a stable limit cycle; `pendjax.region.cycles`). A lookup answers it
    where every bracketing node holds a cycle at the query (`pendjax.atlas.interp`)."""


def outcome_labels(outcome, exists, xp=np):
    """int8 `Label` codes of integration outcomes, the one rule from an outcome to a label.

    `outcome`: a slot k ≥ 0 (converged to that stable equilibrium) or an `Outcome` code; `exists`
    (broadcasting against it): whether a stable equilibrium exists at the state's condition.
    NOT_COMPUTED → INVALID (no result); else, where no stable equilibrium exists,
    NO_STABLE_REGION (whatever the trajectory did: no state lies in a stable region there); else
    a slot → STABLE, UNDECIDED → UNDECIDED, LIMIT_CYCLE → LIMIT_CYCLE, DIVERGED →
    UNSTABLE_REGION_EXISTS. `xp`: the array namespace (numpy, or `jax.numpy` inside a traced
    program).
    """
    outcome = xp.asarray(outcome)
    out = xp.where(outcome >= 0, int(Label.STABLE),
                   xp.where(outcome == int(Outcome.UNDECIDED), int(Label.UNDECIDED),
                            xp.where(outcome == int(Outcome.LIMIT_CYCLE), int(Label.LIMIT_CYCLE),
                                     int(Label.UNSTABLE_REGION_EXISTS))))
    out = xp.where(xp.asarray(exists, bool), out, int(Label.NO_STABLE_REGION))
    return xp.where(outcome == int(Outcome.NOT_COMPUTED), int(Label.INVALID), out).astype(xp.int8)


class EquilibriumKind(enum.IntEnum):
    """Type of an equilibrium from its Jacobian J."""

    STABLE = 0
    """Both eigenvalues have negative real part (det J > 0, tr J < 0)."""
    SADDLE = 1
    """det J < 0."""
    UNSTABLE = 2
    """Unstable node or focus (det J > 0, tr J ≥ 0), or degenerate."""
    NONE = NO_SLOT
    """An empty slot."""


class ContinuationEvent(enum.IntEnum):
    """How the continuation of the primary branch in δ ended (`critical_steering_info`)."""

    SADDLE_NODE = 0
    """The stable branch met a saddle: δ_c found."""
    NO_FOLD = 1
    """No fold up to δ_max or the window's edge (δ_c NaN)."""
    OTHER_EVENT = 2
    """The branch lost stability another way first (Hopf), or the δ = 0 point is not stable."""
    FAILED = 3
    """The continuation did not converge."""


LABEL_COLOURS = {Label.STABLE: "#2ca02c", Label.UNSTABLE_REGION_EXISTS: "#d62728",
                 Label.NO_STABLE_REGION: "#1f77b4", Label.UNDECIDED: "#808080",
                 Label.LIMIT_CYCLE: "#9467bd"}
"""The colour of each stability label in every figure and page (the text copy of the paper loses
its colours; ours are matplotlib's tab:green, tab:red, tab:blue, grey and tab:purple)."""

LABEL_LEGENDS = {Label.STABLE: "stable ○", Label.UNSTABLE_REGION_EXISTS:
                 "unstable, a stable region exists ★", Label.NO_STABLE_REGION:
                 "unstable, no stable region △", Label.UNDECIDED: "undecided",
                 Label.LIMIT_CYCLE: "limit cycle ⬡"}
"""Legend entry of each stability label, with the paper's marker (○ ★ △; ⬡ ours, for a limit
cycle, which the paper does not label)."""


def flag_attributes(codes: type[enum.IntEnum], dtype="i1") -> dict:
    """CF `flag_values` / `flag_meanings` attributes of an enumeration (for stored variables)."""
    members = list(codes)
    return {"flag_values": np.array([int(m) for m in members], dtype=dtype),
            "flag_meanings": " ".join(m.name.lower() for m in members)}


def label_names(codes, kinds: type[enum.IntEnum] = Label):
    """The names of integer codes of `kinds` (default `Label`): a `str` for a scalar code, else an
    object array of `str` of the codes' shape ("?" where a code is not a member). E.g.
    `label_names(pj.classify_states(model, x, cond))` or `label_names(eq.kind, EquilibriumKind)`;
    `Label[name]` maps a name back."""
    a = np.asarray(codes)
    members = {int(m): m.name for m in kinds}
    if a.ndim == 0:
        return members.get(int(a), "?")
    lo, hi = min(members), max(members)
    table = np.full(hi - lo + 2, "?", dtype=object)
    for value, name in members.items():
        table[value - lo] = name
    flat = a.astype(np.int64)
    return table[np.where((flat >= lo) & (flat <= hi), flat - lo, hi - lo + 1)]
