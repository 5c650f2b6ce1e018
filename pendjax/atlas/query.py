"""`Atlas`: the online classifier over an atlas file, in JAX (jitted, batched, differentiable).

`Atlas.open(path)` loads the stability surfaces (the stable intervals of each column, `exists`, the
UNDECIDED counts) of every sweep of an atlas file; `atlas.classify(beta_r, r, vx=..., ...)` labels
states and gives their signed yaw-rate margin, interpolated piecewise linearly over the varying
condition axes and β_r; `atlas.assess(...)` adds the UNDECIDED share of the data behind each
answer. The algorithm is stated in `pendjax.atlas.interp` (shared with the numpy-only
`pendjax.atlas.lookup`, which gives the same answers): labels are `Label.STABLE`,
`UNSTABLE_REGION_EXISTS`, `NO_STABLE_REGION` (docs/model.md §5), `UNDECIDED` (the stored data do
not decide; margin NaN), `LIMIT_CYCLE` (every bracketing node holds a limit cycle there) and
`INVALID` (NaN input, or an out-of-range query with
`out_of_range="nan"`). Outside a JAX transformation an answer also says where it was computed
(`sweep`, `condition`, `clipped`, `nominal`; see `pendjax.atlas.lookup`).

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

from .._validate import is_traced
from ..conventions import Label
from . import choice, contents, interp, rule
from .answers import Assessment, Classification, answered
from .lookup import read_sweeps
from .robust import RobustAnswers

__all__ = ["Assessment", "Atlas", "Classification", "Label"]


def _take(array, index):
    """`array[index]` along the first axis, for indices the algorithm keeps in bounds (so XLA
    skips the bounds handling of a default gather: about 3x faster on XLA:CPU)."""
    return array.at[index].get(mode="promise_in_bounds")


@jax.custom_jvp
def _rounded(product, query):
    """`product` as rounded on its own. XLA:CPU contracts a multiply that feeds an add into one
    fused multiply-add (always: no flag turns it off), which rounds once where numpy rounds
    twice, so margins and the labels of states on an edge would differ from numpy's. The bits
    pass through an exclusive-or with a value the compiler cannot prove zero (NaN ≠ NaN of the
    query: 0 wherever the query has an answer; a NaN query is INVALID whatever its fields), which
    keeps the multiply apart. Differentiable as the identity."""
    bits = jnp.dtype(f"int{8 * product.dtype.itemsize}")
    noise = (query != query).astype(bits)
    return jax.lax.bitcast_convert_type(jax.lax.bitcast_convert_type(product, bits) ^ noise,
                                        product.dtype)


@_rounded.defjvp
def _rounded_jvp(primals, tangents):
    return _rounded(*primals), tangents[0]


JNP = rule.namespace(jnp, _take, _rounded)
"""jax.numpy as the `xp` of `interp.evaluate`."""


CHUNK = 2048
"""Queries per step of a large batch (a loop over chunks keeps the corner gathers in cache:
about twice the throughput of one pass over 10^6 queries on XLA:CPU)."""

_OK = 16
"""The packed answer's imaginary part is the label code + `_OK` where the query is inside +
`_CONFIDENT` where it is confident (codes lie in −8..7, so all three come back exactly)."""

_CONFIDENT = 32


@functools.partial(jax.jit, static_argnums=(0, 5, 6, 7))
def _evaluate(meta, data, beta_r, r, cond, out_of_range, undecided: bool, checked: bool):
    """(label int8, margin, undecided share or None, error, confident, ok) of `interp.evaluate`
    over a batch.

    Each pass returns ONE array per query: XLA:CPU fuses a one-output body into a single loop,
    while with several outputs it splits the gathers into dozens of loops (3x slower). So the
    label (and the inside and confident flags) ride exactly in the imaginary part of a complex
    margin, the error bound takes its own pass, and the undecided share, wanted by `assess`
    only, another. `checked`: a runtime error
    (`equinox.error_if`) where a query lies outside, on the packed answer that every output
    comes from (the label alone, or the share alone, still raises).
    """
    names = [k for k, v in cond.items() if v is not None]
    args = [jnp.asarray(a, dtype=float) for a in (beta_r, r, *(cond[k] for k in names))]

    def answer(b, rr, *values):
        return interp.evaluate(JNP, meta, data, b, rr, dict(zip(names, values)), out_of_range)

    def packed(*xs):
        label, margin, _, _, confident, ok = answer(*xs)
        flags = _OK * ok + _CONFIDENT * confident
        return jax.lax.complex(margin, jnp.asarray(label, margin.dtype) + flags)

    z = _chunked(packed, args)
    confident = z.imag > _CONFIDENT - _OK / 2
    ok = z.imag - _CONFIDENT * confident > _OK / 2
    share = _chunked(lambda *xs: answer(*xs)[2], args) if undecided else None
    error = _chunked(lambda *xs: answer(*xs)[3], args)
    if checked:
        message = f"query outside the axes of sweep {meta.name!r} (out_of_range='error')"
        z = eqx.error_if(z, jnp.logical_not(ok), message)
        share = None if share is None else eqx.error_if(share, jnp.logical_not(ok), message)
    label = (z.imag - _CONFIDENT * confident - _OK * ok).astype(jnp.int8)
    return label, z.real, share, error, confident, ok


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


def _as_numpy(cond: dict) -> dict:
    """`cond` with its given values as numpy arrays (None kept)."""
    return {k: None if v is None else np.asarray(v) for k, v in cond.items()}


@jax.tree_util.register_pytree_node_class
class Atlas(contents.SweepContents, RobustAnswers):
    """The stability surfaces of an atlas file as JAX arrays (a pytree: pass it through `jit`).

    **Attributes:** `metas` (static `SweepMeta` of each sweep), `data` (their arrays, the pytree's
    leaves), `group` (the default sweep of `classify`, or None), `path`.

    **Precision.** The answers are `Lookup`'s bit for bit (labels and margins) wherever the
    arithmetic is float64: with x64 enabled, and, without it, for every call outside a JAX
    transformation, which runs in float64 on the file's values (a scoped `jax.enable_x64`, the
    global setting untouched) and returns float32 margins. Traced by `jit`/`grad`/`vmap`
    without x64 the arithmetic is float32: margins to ~1e-7 rad/s, and a state that close to
    an edge may get another label than `Lookup`'s.
    """

    def __init__(self, metas: tuple, data: tuple, group: str | None = None, path: str = "",
                 source: tuple | None = None):
        self.metas, self.data, self.group, self.path = tuple(metas), tuple(data), group, path
        self._index = {m.name: k for k, m in enumerate(self.metas)}
        self._source, self._wide = source, {}  # the numpy (float64) data, and as float64 JAX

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
        source = tuple(d for _, d in sweeps.values())
        data = tuple(jax.tree.map(jnp.asarray, d) for d in source)
        return cls(metas=metas, data=data, group=group, path=str(path), source=source)

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.metas)

    def _sweep_metas(self):
        return self.metas

    def _numpy(self, name: str):
        """The numpy (float64) data of sweep `name`, which `worst_case` evaluates."""
        if self._source is None:
            raise ValueError("this Atlas was rebuilt by a JAX transformation and holds no numpy "
                             "data: call worst_case on the Atlas that Atlas.open returned")
        return self._source[self._index[name]]

    def classify(self, beta_r, r, *, delta=None, vx=None, slip_f=None, slip_r=None,
                 load_shift=None, params: dict | None = None, group: str | None = None,
                 out_of_range: str = "error") -> Classification:
        """Label and signed margin of states (β_r rad, r rad/s) at conditions (SI units).

        **Arguments:**
        - `beta_r`, `r`, and the condition axes `delta` (rad), `vx` (m/s), `slip_f`, `slip_r`,
          `load_shift` (fractions): arrays that broadcast together. An omitted axis takes the
          sweep's value where the sweep holds it fixed (or tied to another axis).
        - `params`: {parameter path: value(s)} for an atlas with parameter axes
          (`pendjax.atlas.paxes`), e.g. `{"tires.rear.mu": 0.8}` (the path as stored, or the
          model's attribute path `"rear.mu"`); a parameter axis that a sweep varies must be
          given (it has no nominal value), one it holds fixed may be omitted.
        - `group`: the sweep to use; default the one given to `open`, else chosen by coverage
          (`pendjax.atlas.choice.choose`: the first sweep, fewest varying axes first, that holds
          every query, an omitted axis it varies at the atlas's nominal value). Under
          `jit`/`grad`/`vmap` the values are not known, so an atlas with several sweeps needs
          `group`.
        - `out_of_range`: "error" (raise `OutOfRange`; under `jit`, an `equinox` runtime error
          on every output, the label alone included), "clip" or "nan"; see
          `pendjax.atlas.interp`.

        **Returns:** `Classification(label, margin)`: int8 codes of `Label` and margins in rad/s
        (> 0 inside; −inf where no column is stable; NaN where UNDECIDED or INVALID); outside a
        JAX transformation also where it was computed (`sweep`, `condition`, `clipped`,
        `nominal`).
        """
        cond = {"delta": delta, "vx": vx, "slip_f": slip_f, "slip_r": slip_r,
                "load_shift": load_shift, **interp.query_parameters(params)}
        label, margin, _, error, confident, where = self._answer(beta_r, r, cond, group,
                                                                 out_of_range, False)
        return answered(Classification(label, margin), where, error, confident)

    def assess(self, beta_r, r, *, delta=None, vx=None, slip_f=None, slip_r=None,
               load_shift=None, params: dict | None = None, group: str | None = None,
               out_of_range: str = "error") -> Assessment:
        """`classify`, and the share (0..1) of the query's atlas column left UNDECIDED.

        **Returns:** `Assessment(label, margin, undecided)` (`undecided`: NaN where INVALID).
        """
        cond = {"delta": delta, "vx": vx, "slip_f": slip_f, "slip_r": slip_r,
                "load_shift": load_shift, **interp.query_parameters(params)}
        *answer, error, confident, where = self._answer(beta_r, r, cond, group, out_of_range, True)
        return answered(Assessment(*answer), where, error, confident)

    def _answer(self, beta_r, r, cond: dict, group, out_of_range: str, undecided: bool) -> tuple:
        """(label, margin, undecided share or None, error, confident, where: the arguments of
        `answers.answered`, or None under a JAX transformation)."""
        interp.check_arguments(beta_r, r, cond)
        metas = dict(zip(self._index, self.metas))
        traced = is_traced(beta_r, r, *cond.values())
        name, nominal = group or self.group, ()
        if name is None and len(metas) > 1 and traced:
            raise ValueError(f"this atlas has several sweeps ({', '.join(metas)}): pass group= "
                             "when classify runs under jit, grad or vmap")
        if name is None or name not in metas:
            name, cond, nominal = choice.choose(rule.NUMPY, metas, np.asarray(beta_r),
                                                np.asarray(r), _as_numpy(cond), name,
                                                out_of_range)
        k = self._index[name]
        meta = self.metas[k]
        if traced or self._source is None or jax.config.read("jax_enable_x64"):
            *answer, ok = _evaluate(meta, self.data[k], beta_r, r, cond, out_of_range, undecided,
                                    traced and out_of_range == "error")
        else:
            *answer, ok = self._float64(k, beta_r, r, cond, out_of_range, undecided)
        if traced:
            return *answer, None
        if out_of_range == "error":
            interp.check_inside(meta, np.asarray(ok), np.asarray(beta_r), np.asarray(r),
                                _as_numpy(cond))
        return *answer, (meta, beta_r, _as_numpy(cond), nominal)

    def _float64(self, k: int, beta_r, r, cond: dict, out_of_range: str, undecided: bool):
        """`_evaluate` of sweep `k` in float64 without x64 (a scoped `jax.enable_x64` on the
        file's values), the margin, share and error returned as float32."""
        with jax.enable_x64(True):
            if k not in self._wide:
                self._wide[k] = jax.tree.map(jnp.asarray, self._source[k])
            label, margin, share, error, confident, ok = _evaluate(
                self.metas[k], self._wide[k], beta_r, r, cond, out_of_range, undecided, False)
            narrow = functools.partial(jnp.asarray, dtype=jnp.float32)
            return (label, narrow(margin), None if share is None else narrow(share),
                    narrow(error), confident, ok)
