"""The compiled programs of the region path, by name: the documented seam through which tests and
tools count compilations and find what the trace store names; nothing in pendjax calls through it.

`TRACED` holds the programs over a model (and the δ_c and equilibria batches below the region
path), as traced: `traces()` counts their compilations (`eqx.debug.get_num_traces`).
`LABEL_GRID` holds the label grid's own programs (no model inside: `jax.jit`s and trace-store
`StoredProgram`s); `grid_variants()` counts the compiled variants in their jit caches. `STORED`
holds the trace-store programs of `stable_region` (their `.name` is the stored file's prefix).
"""

from __future__ import annotations

import equinox as eqx

from .. import critical, equilibrium
from .._jaxinternals import jit_cache_size
from . import engine, points, queue, recheck, refine

TRACED = {"prepare": engine._prepare.traced, "queue": queue.chunk_traces,
          "critical": critical._critical.traced, "equilibria": equilibrium._equilibria.traced}
"""name → the traced program over a model: preparation, work-queue chunk, δ_c, equilibria."""

LABEL_GRID = {"nonzero": points.nonzero, "slice": points._slice, "write": points._write,
              "level": refine._level, "frame": refine._frame, "assemble": refine._assemble,
              "recheck_mask": recheck.recheck_mask, "summarise": engine._summarise,
              "seeds": engine._seeds}
"""name → a program of the label grid alone (list points, write labels, refinement levels,
their frame and assembly, the re-check's mask, the summary, refinement seeds)."""

STORED = {"prepare": engine._prepare.program, "queue": queue._chunk, "level": refine._level,
          "summarise": engine._summarise}
"""name → the `tracestore.StoredProgram`s `stable_region` runs (preparation, queue chunk,
refinement level, summary)."""


def traces() -> dict[str, int]:
    """name → compilations so far of each program of `TRACED`."""
    return {name: eqx.debug.get_num_traces(p) for name, p in TRACED.items()}


def grid_variants() -> int | None:
    """Compiled variants held by the jit caches of the `LABEL_GRID` programs, all together; None
    where this JAX does not say (`_jaxinternals.jit_cache_size`: one warning line)."""
    sizes = [jit_cache_size(getattr(p, "jitted", p)) for p in LABEL_GRID.values()]
    return None if None in sizes else sum(sizes)
