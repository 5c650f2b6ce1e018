"""The schema of the atlas format: its versions, root attributes, axes and variables (numpy only).

`VARIABLES` is every variable of a sweep group (`Var`: shape kind, dtype, fill value, units,
codes); `GroupLayout` is what a writer needs to lay out one group. The writer (`writer`), the
layout check (`check`) and the reader (`reader`) all take the format from here.
"""

from __future__ import annotations

import dataclasses
import enum
import json
from collections.abc import Mapping

import numpy as np

from ... import conventions as cv
from ...clipping import SIDE_LONG_NAMES, SIDES, edge_record
from ...columns import limit_cycle_columns as limit_cycle_columns
from ...columns import undecided_per_column as undecided_per_column
from ...conventions import NO_SLOT, EquilibriumKind, Outcome
from .. import provenance

FORMAT = "pendjax-atlas"
FORMAT_VERSION = 7
"""Root attributes `format` and `format_version`: readers refuse other names and newer versions.
Version 2 marks an empty slot (`eq_kind`) and no primary equilibrium (`primary`) with `NO_SLOT`
(−4); version 1 marked both with −1 (`V1_NO_SLOT`). Version 3 adds the stable intervals of each
column (`interval_lo`, `interval_hi`, `n_intervals`), its UNDECIDED count (`n_undecided_column`),
Fletcher-32 checksums on every dataset and the CF and provenance attributes; `SweepData.read`
derives the new variables of an older file (`SweepData._derived`). Version 4 adds a checksum of
the attributes of every object (`integrity.ATTRIBUTES_SHA256`) and why each δ_c is NaN
(`delta_c_reason`, `delta_c_neg_reason`; not derivable: an older file has no reason). Version 5
adds where the window clips each condition's stable set (`edge_points`, `edge_fraction` along the
`side` index axis, `pendjax.clipping`), the LIMIT_CYCLE code of `labels` with its counts
(`n_limit_cycle`, `n_limit_cycle_column`) and per-column r-run (`limit_cycle_lo`,
`limit_cycle_hi`), both derived from the labels for an older file (which hold no LIMIT_CYCLE: it
was built without cycle detection), and the error bound of the classifier's margin at each node
(`margin_error`, written when the build finishes, `pendjax.atlas.bound`; not derivable: an older
file's answers have no bound). Version 6 adds the record of an adaptive sweep (the group
attribute `refinement`, JSON: its settings, the round that inserted each node of each refined
axis and why the rounds stopped, `pendjax.atlas.refinement`); an older file has no adaptive
sweep. Version 7 adds the sensitivity datasets of a sweep whose spec asks for them (`SENSITIVITY`:
the derivatives `d_<surface>` of area, r_lo, r_hi, delta_c and delta_c_neg along the index axis
`wrt`, the parameters the group attribute `sensitivity` lists, and their elasticities
`e_<surface>`, `pendjax.atlas.derivatives`); and parameter axes: a sweep's dimensions may begin with
model parameter paths (`is_parameter`: `tires.rear.mu`, `vehicle.lf`; `pendjax.atlas.paxes`), each
a dimension scale with its units and long name; an older file has neither."""

PARAMETER_SINCE = 7
"""The format version that introduced parameter axes."""


def is_parameter(dim: str) -> bool:
    """Whether a stored dimension is a parameter axis: its name is a dotted parameter path
    (condition axes and index axes have no dot)."""
    return "." in dim


GROUP_EXTRA = ("refinement", "stage_of", "stage_round", "stage_axis")
"""Group attributes beyond dims, ties, description and sensitivity: `refinement` (version 6) on
an adaptive sweep of a complete file; the `stage_*` ones only on the stage groups of a `.part` file
(`pendjax.atlas.store.stages`)."""

LIBVER = ("v110", "v110")
"""HDF5 object formats of the files written (HDF5 ≥ 1.10 reads them): their object headers and
chunk indexes carry checksums too, so a damaged header is an error rather than a silent change."""

CONVENTIONS = "CF-1.10"
REFERENCES = ("J. Yi, J. Li, J. Lu, Z. Liu, \"On the Stability and Agility of Aggressive Vehicle "
              "Maneuvers: A Pendulum-Turn Maneuver Example\", IEEE Transactions on Control Systems "
              "Technology 20(3), 663 ff., May 2012")
"""The root attribute `references`: the paper whose model and stability notions the atlas maps
(its DOI is left out: it could not be checked against a source)."""

V1_NO_SLOT = -1
"""Format version 1's code of an empty slot in `eq_kind` and of no primary equilibrium in
`primary`; `SweepData.read` translates it to `NO_SLOT`, so a version 1 file reads as version 2."""

DERIVED = ("interval_lo", "interval_hi", "n_intervals", "n_undecided_column", "edge_points",
           "edge_fraction", "n_limit_cycle", "n_limit_cycle_column", "limit_cycle_lo",
           "limit_cycle_hi")
"""The version 3 and 5 variables `SweepData.read` derives for an older file
(`SweepData._derived`)."""

SLOT_CODED = ("eq_kind", "primary")
"""The variables whose "no slot" code changed from `V1_NO_SLOT` (version 1) to `NO_SLOT`."""

DEPENDENCIES = ("jax", "jaxlib", "numpy", "h5py", "equinox", "scipy")
"""The packages whose versions a file records (`version_<package>` root attributes)."""

ROOT_TEXT = ("Conventions", "title", "source", "references", "history", "created", "completed",
             "spec", "spec_sha256", "spec_source", "tire_files", "sweeps", "pendjax_version",
             *provenance.PARTS)
"""The root attributes that are text (and every `version_<package>`); `complete` is 0 or 1."""

INDEX_AXES = {"slot": "equilibrium slot (sorted by beta_r)",
              "eig": "eigenvalue index (larger real part first)",
              "interval": "stable r-interval of a column (ascending r)",
              "side": "side of the analysis window: " + ", ".join(
                  f"{k} {name}" for k, name in enumerate(SIDE_LONG_NAMES))}
"""The integer index dimensions (values 0..n−1) and their long names; `interval` from version 3,
`side` (`len(SIDES)` values) from version 5 (`index_axes`)."""
INDEX_SINCE = {"interval": 3, "side": 5}
"""The format version that introduced each index axis (the others: version 1)."""
WRT = "wrt"
WRT_LONG_NAME = ("parameter a derivative is taken with respect to (index into the group "
                 "attribute 'sensitivity')")
"""The index axis of the sensitivity datasets (version 7), only in a group with the attribute
`sensitivity` (JSON: a list of {path, value, units, symbol, long_name}, one per index)."""
SIDE_COUNT = len(SIDES)
"""The size of the `side` index axis: the window's four sides (`pendjax.clipping.SIDES`)."""


def index_axes(version: int) -> tuple[str, ...]:
    """The index axes a file of format `version` holds."""
    return tuple(k for k in INDEX_AXES if INDEX_SINCE.get(k, 1) <= version)

_EXTRA_DIMS = {"cond": (), "cond+beta_r": ("beta_r",), "cond+beta_r+interval": ("beta_r", "interval"),
               "cond+grid": ("beta_r", "r"), "cond+slot": ("slot",), "cond+slot+eig": ("slot", "eig"),
               "cond+side": ("side",), "cond+wrt": ("wrt",), "cond+beta_r+wrt": ("beta_r", "wrt"),
               "reduced+wrt": ("wrt",)}
"""The dimensions a shape kind of `Var.dims` adds after the condition dimensions."""


@dataclasses.dataclass(frozen=True)
class Var:
    """One stored variable: `dims` is a shape kind ("cond", "cond+beta_r", "cond+beta_r+interval",
    "cond+grid", "cond+slot", "cond+slot+eig", "cond+side", "reduced" = the condition dims without
    `delta`; "cond+wrt", "cond+beta_r+wrt", "reduced+wrt": a sensitivity dataset).

    - `flags`: the codes of the variable, written as CF `flag_values`/`flag_meanings`: a code
      enumeration, or (value, meaning) pairs; `slots`: the slot indices 0..K−1 are codes too.
    - `since`: the format version that introduced the variable (older files: `SweepData.read`
      derives those of `DERIVED`; the others an older file does not have).
    """

    dims: str
    dtype: str
    fill: float | int
    units: str
    long_name: str
    job: str = "region"
    flags: type[enum.IntEnum] | tuple[tuple[int, str], ...] | None = None
    slots: bool = False
    since: int = 1

    def dimensions(self, cond_dims: tuple[str, ...]) -> tuple[str, ...]:
        """The dimension names of the variable in a group whose condition dimensions are
        `cond_dims`."""
        if self.dims.startswith("reduced"):
            return tuple(d for d in cond_dims if d != "delta") + _EXTRA_DIMS.get(self.dims, ())
        return tuple(cond_dims) + _EXTRA_DIMS[self.dims]

    @property
    def sensitivity(self) -> bool:
        """Whether the variable is a sensitivity dataset (stored only where a group has `wrt`)."""
        return self.dims.endswith("+wrt")

    def flag_attributes(self, slots: int) -> dict:
        """The CF `flag_values`/`flag_meanings` of a coded variable (`slots`: the group's K)."""
        if isinstance(self.flags, type):  # a code enumeration: the vocabulary's attributes
            codes = cv.flag_attributes(self.flags, self.dtype)
            pairs = list(zip(codes["flag_values"].tolist(), codes["flag_meanings"].split()))
        else:
            pairs = list(self.flags)
        pairs += [(k, f"slot_{k}") for k in range(slots)] if self.slots else []
        return {"flag_values": np.array([v for v, _ in pairs], dtype=self.dtype),
                "flag_meanings": " ".join(m for _, m in pairs)}


def _codes(*members) -> str:
    """`members` of a code enumeration in words, e.g. "-1 diverged, -2 undecided"."""
    return ", ".join(f"{int(m)} {m.name.lower()}" for m in members)


_MASK = ((0, "no"), (1, "yes"))
"""The codes of a 0/1 variable."""

_REASON_FLAGS = (*((int(e), e.name.lower()) for e in cv.ContinuationEvent),
                 (int(Outcome.NOT_COMPUTED), "not_computed"))
"""The codes of `delta_c_reason`: a `ContinuationEvent`, or not computed (the fill value)."""
_REASONS = ("0 saddle_node (delta_c found), 1 no_fold (none up to delta_max or the window's "
            "edge), 2 other_event (the branch lost stability another way first, e.g. Hopf, or is "
            "not stable at delta = 0), 3 failed (the continuation did not converge)")

SURFACES = {
    "area": ("cond+wrt", "rad^2/s", "region", "the separatrix crossings of the boundary cells"),
    "r_lo": ("cond+beta_r+wrt", cv.R.units, "region", "the separatrix crossing at the edge; 0 "
             "where the edge is a window edge or a midpoint"),
    "r_hi": ("cond+beta_r+wrt", cv.R.units, "region", "the separatrix crossing at the edge; 0 "
             "where the edge is a window edge or a midpoint"),
    "delta_c": ("reduced+wrt", cv.DELTA.units, "critical", "implicit function theorem at the fold"),
    "delta_c_neg": ("reduced+wrt", cv.DELTA.units, "critical",
                    "implicit function theorem at the fold"),
}
"""The surfaces a sweep's sensitivity datasets differentiate (version 7): name → (shape kind,
units, the job that writes them, how the derivative is taken)."""

VARIABLES: Mapping[str, Var] = {
    "labels": Var("cond+grid", "i1", Outcome.NOT_COMPUTED, "1",
                  "attractor slot of each grid point (index into eq_*), "
                  + _codes(Outcome.DIVERGED, Outcome.UNDECIDED, Outcome.LIMIT_CYCLE), flags=Outcome,
                  slots=True),
    "r_lo": Var("cond+beta_r", "f", np.nan, cv.R.units,
                "lower bound of the stable region in each beta_r column (NaN: no stable point)"),
    "r_hi": Var("cond+beta_r", "f", np.nan, cv.R.units,
                "upper bound of the stable region in each beta_r column (NaN: no stable point)"),
    "interval_lo": Var("cond+beta_r+interval", "f", np.nan, cv.R.units,
                       "lower bound of each stable r-interval of a beta_r column, ascending "
                       "(NaN: no such interval)", since=3),
    "interval_hi": Var("cond+beta_r+interval", "f", np.nan, cv.R.units,
                       "upper bound of each stable r-interval of a beta_r column (NaN: no such "
                       "interval)", since=3),
    "n_intervals": Var("cond+beta_r", "i2", -1, "1",
                       "stable r-intervals in each beta_r column (beyond the interval dimension "
                       "only the first are stored)", since=3),
    "n_undecided_column": Var("cond+beta_r", "i2", -1, "1",
                              "grid points of each beta_r column left UNDECIDED at the horizon",
                              since=3),
    "n_limit_cycle_column": Var("cond+beta_r", "i2", -1, "1",
                                "grid points of each beta_r column found on a limit cycle",
                                since=5),
    "limit_cycle_lo": Var("cond+beta_r", "f", np.nan, cv.R.units,
                          "lowest r of a column's limit-cycle points where they form one run of "
                          "grid points (NaN: none, or several runs)", since=5),
    "limit_cycle_hi": Var("cond+beta_r", "f", np.nan, cv.R.units,
                          "highest r of a column's limit-cycle points where they form one run "
                          "(NaN: none, or several runs)", since=5),
    "multi_interval": Var("cond+beta_r", "i1", 0, "1",
                          "1 where a column's stable points form more than one interval", flags=_MASK),
    "area": Var("cond", "f", np.nan, "rad^2/s", "area of the stable region within the window "
                "(of its part within the window where edge_points > 0)"),
    "edge_points": Var("cond+side", "i2", -1, "1",
                       "stable grid points on each side of the window (> 0: the stable set goes "
                       "on beyond the window there, the window clips it)", since=5),
    "edge_fraction": Var("cond+side", "f", np.nan, "1",
                         "stable share of the length of each side of the window (an end point of "
                         "the side counts half a grid step)", since=5),
    "exists": Var("cond", "i1", 0, "1", "1 where a stable equilibrium exists (in the escape box)",
                  flags=_MASK),
    "primary": Var("cond", "i1", NO_SLOT, "1",
                   f"slot of the primary stable equilibrium ({NO_SLOT}: none)",
                   flags=((NO_SLOT, "none"),), slots=True),
    "n_stable": Var("cond", "i4", -1, "1", "grid points in the stable region"),
    "n_diverged": Var("cond", "i4", -1, "1", "grid points whose trajectory diverged"),
    "n_undecided": Var("cond", "i4", -1, "1", "grid points left UNDECIDED at the horizon"),
    "n_limit_cycle": Var("cond", "i4", -1, "1", "grid points found on a limit cycle", since=5),
    "eq_beta_r": Var("cond+slot", "f", np.nan, cv.BETA_R.units,
                     "equilibrium beta_r, searched over the escape box (NaN: empty slot)"),
    "eq_r": Var("cond+slot", "f", np.nan, cv.R.units, "equilibrium yaw rate (NaN: empty slot)"),
    "eq_kind": Var("cond+slot", "i1", EquilibriumKind.NONE, "1",
                   f"equilibrium type: {_codes(*EquilibriumKind)} (empty slot)",
                   flags=EquilibriumKind),
    "eq_eig_re": Var("cond+slot+eig", "f", np.nan, "1/s", "real part of the Jacobian eigenvalues"),
    "eq_eig_im": Var("cond+slot+eig", "f", np.nan, "1/s", "imaginary part of the Jacobian eigenvalues"),
    "done": Var("cond", "i1", 0, "1", "1 where the region of the condition has been written",
                flags=_MASK),
    "delta_c": Var("reduced", "f", np.nan, cv.DELTA.units,
                   "critical steering angle delta_c > 0 (saddle-node of the primary branch; NaN: none)",
                   "critical"),
    "delta_c_neg": Var("reduced", "f", np.nan, cv.DELTA.units,
                       "critical steering angle delta_c(-) < 0 (NaN: none)", "critical"),
    "delta_c_reason": Var("reduced", "i1", Outcome.NOT_COMPUTED, "1",
                          f"how the continuation towards delta_c > 0 ended: {_REASONS}",
                          "critical", flags=_REASON_FLAGS, since=4),
    "delta_c_neg_reason": Var("reduced", "i1", Outcome.NOT_COMPUTED, "1",
                              f"how the continuation towards delta_c(-) < 0 ended: {_REASONS}",
                              "critical", flags=_REASON_FLAGS, since=4),
    "margin_error": Var("cond+beta_r", "f", np.nan, cv.R.units,
                        "error bound of the classifier's margin next to each node: the r "
                        "resolution plus the leave-one-out interpolation error of the interval "
                        "edges (pendjax.atlas.bound)", "finish", since=5),
    "critical_done": Var("reduced", "i1", 0, "1", "1 where delta_c has been written", "critical",
                         flags=_MASK),
    **{f"d_{k}": Var(dims, "f", np.nan, f"{units} per unit of the parameter", f"derivative of {k} "
                     f"with respect to each parameter of wrt, labels held fixed ({what}; NaN: {k} "
                     "is NaN)", job, since=7) for k, (dims, units, job, what) in SURFACES.items()},
    **{f"e_{k}": Var(dims, "f", np.nan, "1", f"elasticity (p/{k}) d{k}/dp of {k} with respect "
                     f"to each parameter p of wrt (NaN: p or {k} is 0 or NaN)", job, since=7)
       for k, (dims, units, job, _) in SURFACES.items()},
}
"""Every variable of a sweep group; `done`/`critical_done` are the resume masks of the two jobs;
`margin_error` (job "finish") is computed from the others when every job is done
(`AtlasWriter.finish`)."""

JOBS = {"region": "done", "critical": "critical_done"}
"""Job name → its done mask. A job writes the variables whose `Var.job` is its name."""


def job_variables(job: str) -> tuple[str, ...]:
    """The variables job `job` writes (its done mask aside)."""
    return tuple(k for k, v in VARIABLES.items() if v.job == job and k != JOBS[job])


def edge_variables(labels) -> dict[str, np.ndarray]:
    """`edge_points` (int16) and `edge_fraction` (float64) of grid labels (..., nβ, nr)
    (`pendjax.clipping.edge_record` of the stable points, labels ≥ 0)."""
    points, fraction = edge_record(np.asarray(labels) >= 0)
    return {"edge_points": points.astype(np.int16), "edge_fraction": fraction}


@dataclasses.dataclass(frozen=True, eq=False)
class Axis:
    """A coordinate axis: values, units and a long name; `along` names the leader dimension of a
    tied axis (stored as a coordinate along that dimension instead of as a dimension)."""

    name: str
    values: np.ndarray
    units: str
    long_name: str
    along: str | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class GroupLayout:
    """What `AtlasWriter.create` needs to lay out one sweep group.

    - `dims`: the condition dimensions (in order); `tied`: tied axes (`Axis.along` set).
    - `beta_r`, `r`: the grid axes; `slots`: equilibrium slots K; `dtype`: float dtype of the data.
    - `critical`: whether the group stores delta_c (the "critical" job).
    - `attrs`: further group attributes (of `GROUP_EXTRA`: an adaptive sweep's record, a stage
      group's place in the build, `pendjax.atlas.store.stages`).
    - `sensitivity`: the group attribute `sensitivity` (JSON, version 7) of a sweep that stores
      the sensitivity datasets ("": none): the parameters along `wrt`.
    """

    name: str
    dims: tuple[Axis, ...]
    tied: tuple[Axis, ...]
    beta_r: Axis
    r: Axis
    slots: int
    dtype: str = "f8"
    critical: bool = True
    description: str = ""
    attrs: Mapping = dataclasses.field(default_factory=dict)
    sensitivity: str = ""

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(a.values.size for a in self.dims)


def sensitivity_record(text: str, size: int | None = None) -> list[dict]:
    """The parameters of a group attribute `sensitivity` (JSON: a list of {path, value, units,
    symbol, long_name}); `size`: the length of the group's `wrt` axis it must match. Raises
    ValueError naming what is wrong."""
    try:
        record = json.loads(text)
        ok = isinstance(record, list) and all(
            isinstance(p, dict) and isinstance(p.get("path"), str) and isinstance(p.get("units"), str)
            and isinstance(p.get("value"), (int, float)) for p in record)
    except ValueError:
        ok = False
    if not ok or not record:
        raise ValueError("attribute 'sensitivity' is not a list of parameters {path, value, units, "
                         "...}")
    if size is not None and len(record) != size:
        raise ValueError(f"attribute 'sensitivity' lists {len(record)} parameters, the axis wrt "
                         f"holds {size}")
    return record


def as_text(value) -> str:
    """An HDF5 string attribute as `str` (h5py gives `bytes` for fixed-length strings)."""
    return value.decode(errors="replace") if isinstance(value, bytes) else str(value)
