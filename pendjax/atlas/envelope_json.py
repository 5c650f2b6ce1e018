"""The envelopes of an atlas as one JSON document (`pendjax atlas envelope ATLAS --json FILE`):
per node, the inscribed envelope (`pendjax.atlas.envelopes.sweep_envelopes`) beside the
hand-built envelope of Beal and Gerdes (`pendjax.beal_gerdes`) for the atlas's model (its stored
spec) at the node's condition, and how the two compare on the node's grid
(docs/atlas-format.md, "Envelopes"). It needs JAX (the model's tires), the rest of the envelope
code does not.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..envelope import DEFAULT_K
from .envelopes import (JSON_FORMAT, JSON_VERSION, comparison, node_labels, nodes, sweep_envelopes,
                        sweep_names)
from .store import open_atlas


def handling_envelopes(model, s) -> list[tuple]:
    """(`HandlingLimits`, `Envelope`) of the Beal–Gerdes envelope of `model` at each node of sweep
    `s` (flat C order), its stable area the stored one; the envelope None where the rear tire has
    no force peak (`limits_envelope` refuses it)."""
    from .. import Condition
    from ..beal_gerdes import limits, limits_envelope

    area = s.read("area").reshape(-1)
    out = []
    for i, c in enumerate(nodes(s)):
        lim = limits(model, Condition(**c))
        try:
            out.append((lim, limits_envelope(lim, float(area[i]))))
        except ValueError:
            out.append((lim, None))
    return out


def _model(atlas):
    """The `RearSlipModel` of the atlas's stored spec (a .tir file it names read again, relative to
    the atlas, and refused if it changed since the build: `tire_files.stored_spec`)."""
    from .tire_files import stored_spec

    return stored_spec(atlas, atlas.path).model()


def atlas_json(path, sweeps=None, k: int = DEFAULT_K) -> dict:
    """The envelopes of the atlas at `path` (the `sweeps` named, or all) as one JSON object:
    `format`, `version`, `atlas`, `k`, `units` and per sweep a list of nodes, each with its
    `index` (per condition dim), `condition` (every condition value, SI), `envelope` (the
    inscribed one, `Envelope.to_json`), `handling` (Beal–Gerdes: its `Envelope.to_json` with
    `mu`, `r_max`, `alpha_pos`, `alpha_neg`, `pure_slip`; None where the rear tire has no force
    peak) and `comparison` (the hand-built envelope on the node's grid, `comparison`; None
    likewise)."""
    with open_atlas(path) as atlas:
        names = sweep_names(atlas, sweeps)
        model = _model(atlas)
        out = {"format": JSON_FORMAT, "version": JSON_VERSION, "atlas": str(path), "k": int(k),
               "units": {"beta_r": "rad", "r": "rad/s", "area": "rad^2/s",
                         "rows": "A[i][0] beta_r + A[i][1] r <= b[i], A rows of unit norm"},
               "sweeps": {}}
        for name in names:
            s = atlas[name]
            axes = (s.axis("beta_r"), s.axis("r"))
            labels = node_labels(s)
            entries = []
            for i, (env, (lim, hand), cond) in enumerate(zip(sweep_envelopes(s, k, labels),
                                                             handling_envelopes(model, s), nodes(s))):
                entries.append({
                    "index": dict(zip(s.dims, map(int, np.unravel_index(i, s.shape)))),
                    "condition": cond, "envelope": env.to_json(),
                    "handling": None if hand is None else {**hand.to_json(), **dataclasses.asdict(lim)},
                    "comparison": None if hand is None else comparison(hand, labels[i], axes)})
            out["sweeps"][name] = entries
    return out
