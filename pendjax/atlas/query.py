"""`Atlas`: the online classifier over an atlas file, in JAX (jitted, batched, differentiable).

`Atlas.open(path)` loads the stability surfaces (the stable intervals of each column, `exists`, the
UNDECIDED counts) of every sweep of an atlas file; `atlas.classify(beta_r, r, vx=..., ...)` labels
states and gives their signed yaw-rate margin, interpolated piecewise linearly over the varying
condition axes and β_r; `atlas.assess(...)` adds the UNDECIDED share of the data behind each
answer. The algorithm is stated in `pendjax.atlas.interp` (shared with the numpy-only
`pendjax.atlas.lookup`, which gives the same answers): labels are `Label.STABLE`,
`UNSTABLE_REGION_EXISTS`, `NO_STABLE_REGION` (docs/model.md §5), `UNDECIDED` (the stored data do
not decide; margin NaN) and `INVALID` (NaN input, or an out-of-range query with
`out_of_range="nan"`).

The margin is differentiable in the state and in the condition (`jax.grad` works: it is linear
inside each simplex of an atlas cell), so a controller can use its gradient.

    atlas = pj.Atlas.open("atlas/paper.h5")
    label, margin = atlas.classify(0.02, 0.1, vx=30.0)            # the "vx" sweep
    g = jax.grad(lambda r: atlas.classify(0.02, r, vx=30.0, group="vx").margin)(0.1)
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..conventions import Label
from . import contents, interp
from .interp import Assessment, Classification
from .lookup import read_sweeps

__all__ = ["Assessment", "Atlas", "Classification", "Label"]


def _take(array, index):
    """`array[index]` along the first axis, for indices the algorithm keeps in bounds (so XLA
    skips the bounds handling of a default gather: about 3x faster on XLA:CPU)."""
    return array.at[index].get(mode="promise_in_bounds")


JNP = interp.namespace(jnp, _take)
"""jax.numpy as the `xp` of `interp.evaluate`."""


CHUNK = 2048
"""Queries per step of a large batch (a loop over chunks keeps the corner gathers in cache:
about twice the throughput of one pass over 10^6 queries on XLA:CPU)."""

_OK = 16
"""The packed answer's imaginary part is the label code + `_OK` where the query is inside (codes
lie in −8..7, so both come back exactly)."""


@functools.partial(jax.jit, static_argnums=(0, 5, 6))
def _evaluate(meta, data, beta_r, r, cond, out_of_range, undecided: bool):
    """(label int8, margin, undecided share or None, ok) of `interp.evaluate` over a batch.

    Each pass returns ONE array per query: XLA:CPU fuses a one-output body into a single loop,
    while with several outputs it splits the gathers into dozens of loops (3x slower). So the
    label (and the inside flag) ride exactly in the imaginary part of a complex margin, and the
    undecided share, wanted by `assess` only, takes its own pass.
    """
    names = [k for k, v in cond.items() if v is not None]
    args = [jnp.asarray(a, dtype=float) for a in (beta_r, r, *(cond[k] for k in names))]

    def answer(b, rr, *values):
        return interp.evaluate(JNP, meta, data, b, rr, dict(zip(names, values)), out_of_range)

    def packed(*xs):
        label, margin, _, ok = answer(*xs)
        return jax.lax.complex(margin, jnp.asarray(label, margin.dtype) + _OK * ok)

    z = _chunked(packed, args)
    ok = z.imag > _OK / 2
    label = (z.imag - _OK * ok).astype(jnp.int8)
    share = _chunked(lambda *xs: answer(*xs)[2], args) if undecided else None
    return label, z.real, share, ok


def _chunked(fn, args: list):
    """`fn(*args)` (one output array, elementwise over the broadcast `args`), `CHUNK` queries at a
    time where the batch is larger: each step slices its chunk out of the flat arguments and
    writes its answers in place (no padded copies); the last chunk is moved back to end at the
    batch's end, overlapping the one before with the same queries, hence the same answers."""
    shape = jnp.broadcast_shapes(*(a.shape for a in args))
    size = int(np.prod(shape, dtype=np.int64))
    if size <= CHUNK:
        return jnp.broadcast_to(fn(*args), shape)
    flat = [jnp.broadcast_to(a, shape).reshape(-1) for a in args]
    kind = jax.eval_shape(fn, *(jax.ShapeDtypeStruct((CHUNK,), a.dtype) for a in flat))

    def step(i, out):
        start = jnp.minimum(i * CHUNK, size - CHUNK)
        part = fn(*(jax.lax.dynamic_slice(a, (start,), (CHUNK,)) for a in flat))
        return jax.lax.dynamic_update_slice(out, part, (start,))

    out = jax.lax.fori_loop(0, -(-size // CHUNK), step, jnp.zeros(size, kind.dtype))
    return out.reshape(shape)


def _traced(*values) -> bool:
    return any(isinstance(v, jax.core.Tracer) for v in values)


def _as_numpy(cond: dict) -> dict:
    """`cond` with its given values as numpy arrays (None kept)."""
    return {k: None if v is None else np.asarray(v) for k, v in cond.items()}


@jax.tree_util.register_pytree_node_class
class Atlas(contents.SweepContents):
    """The stability surfaces of an atlas file as JAX arrays (a pytree: pass it through `jit`).

    **Attributes:** `metas` (static `SweepMeta` of each sweep), `data` (their arrays, the pytree's
    leaves), `group` (the default sweep of `classify`, or None), `path`.
    """

    def __init__(self, metas: tuple, data: tuple, group: str | None = None, path: str = ""):
        self.metas, self.data, self.group, self.path = tuple(metas), tuple(data), group, path
        self._index = {m.name: k for k, m in enumerate(self.metas)}

    def tree_flatten(self):
        return self.data, (self.metas, self.group, self.path)

    @classmethod
    def tree_unflatten(cls, aux, data):
        return cls(aux[0], data, *aux[1:])

    @classmethod
    def open(cls, path, group: str | None = None) -> Atlas:
        """Load an atlas file: every sweep, or only `group` (then the default of `classify`).

        Raises `AtlasError` for a missing, foreign, damaged or incomplete file (the message says
        how to finish an interrupted build) or an unknown group.
        """
        sweeps = read_sweeps(path, group)
        metas = tuple(m for m, _ in sweeps.values())
        data = tuple(jax.tree.map(jnp.asarray, d) for _, d in sweeps.values())
        return cls(metas=metas, data=data, group=group, path=str(path))

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.metas)

    def _sweep_metas(self):
        return self.metas

    def classify(self, beta_r, r, *, delta=None, vx=None, slip_f=None, slip_r=None,
                 load_shift=None, group: str | None = None,
                 out_of_range: str = "error") -> Classification:
        """Label and signed margin of states (β_r rad, r rad/s) at conditions (SI units).

        **Arguments:**
        - `beta_r`, `r`, and the condition axes `delta` (rad), `vx` (m/s), `slip_f`, `slip_r`,
          `load_shift` (fractions): arrays that broadcast together. An omitted axis takes the
          sweep's value where the sweep holds it fixed (or tied to another axis).
        - `group`: the sweep to use; default the one given to `open`, else the first sweep (fewest
          varying axes first, then file order) that takes these arguments and covers every query,
          or where none covers all, the one covering most. Under `jit`/`grad`/`vmap` the values
          are not known, so an atlas with several sweeps needs `group`.
        - `out_of_range`: "error" (raise `OutOfRange`; under `jit`, an `equinox` runtime error),
          "clip" or "nan"; see `pendjax.atlas.interp`.

        **Returns:** `Classification(label, margin)`: int8 codes of `Label` and margins in rad/s
        (> 0 inside; −inf where no column is stable; NaN where UNDECIDED or INVALID).
        """
        cond = {"delta": delta, "vx": vx, "slip_f": slip_f, "slip_r": slip_r, "load_shift": load_shift}
        return Classification(*self._answer(beta_r, r, cond, group, out_of_range, False)[:2])

    def assess(self, beta_r, r, *, delta=None, vx=None, slip_f=None, slip_r=None,
               load_shift=None, group: str | None = None,
               out_of_range: str = "error") -> Assessment:
        """`classify`, and the share (0..1) of the query's atlas column left UNDECIDED.

        **Returns:** `Assessment(label, margin, undecided)` (`undecided`: NaN where INVALID).
        """
        cond = {"delta": delta, "vx": vx, "slip_f": slip_f, "slip_r": slip_r, "load_shift": load_shift}
        return Assessment(*self._answer(beta_r, r, cond, group, out_of_range, True))

    def _answer(self, beta_r, r, cond: dict, group, out_of_range: str, undecided: bool) -> tuple:
        interp.check_arguments(beta_r, r, cond)
        metas = dict(zip(self._index, self.metas))
        traced = _traced(beta_r, r, *cond.values())
        name = group or self.group
        if name is None and len(metas) > 1 and traced:
            raise ValueError(f"this atlas has several sweeps ({', '.join(metas)}): pass group= "
                             "when classify runs under jit, grad or vmap")
        if name is None or name not in metas:
            name = interp.choose(interp.NUMPY, metas, np.asarray(beta_r), np.asarray(r),
                                 _as_numpy(cond), name)
        k = self._index[name]
        label, margin, undecided, ok = _evaluate(self.metas[k], self.data[k], beta_r, r, cond,
                                                 out_of_range, undecided)
        if out_of_range == "error":
            if traced:
                margin = eqx.error_if(margin, jnp.logical_not(ok),
                                      f"query outside the axes of sweep {name!r} "
                                      "(out_of_range='error')")
            else:
                interp.check_inside(self.metas[k], np.asarray(ok), np.asarray(beta_r),
                                    np.asarray(r), _as_numpy(cond))
        return label, margin, undecided
