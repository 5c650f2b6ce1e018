"""Stable-handling envelopes of an atlas's nodes, numpy only (`pendjax atlas envelope`, the C
export's `--envelope K`, scripts/check_envelope.py).

Per node (condition) of a sweep, in the flat C order of its condition dims (`nodes`):
`sweep_envelopes` gives `pendjax.envelope.inscribed` of the stored `labels`,
`interval_lo`/`interval_hi` and `area`; `comparison` counts, on the node's grid, the stable points
a (hand-built) envelope misses and its points that are not stable; `summary` sums up an
`pendjax.atlas.envelope_json` document (docs/atlas-format.md, "Envelopes"), `read_json` reads it.
"""

from __future__ import annotations

import numpy as np

from ..conventions import CONDITION_NAMES
from ..envelope import DEFAULT_K, Envelope, inscribed
from .errors import AtlasError

JSON_FORMAT = "pendjax-envelopes"
JSON_VERSION = 1


def nodes(s) -> list[dict[str, float]]:
    """The condition (name → value, SI; its parameter axes, format version 7, then every one of
    `CONDITION_NAMES`, tied ones from their leader's index) of each node of sweep `s`, in flat C
    order over `s.dims`."""
    names = (*(d for d in (*s.dims, *s.ties) if "." in d), *CONDITION_NAMES)
    out = []
    for index in np.ndindex(s.shape):
        at = dict(zip(s.dims, index))
        cond = {}
        for name in names:
            lead = s.ties.get(name, name)
            cond[name] = float(s.axis(name)[at[lead]])
        out.append(cond)
    return out


def node_labels(s):
    """The labels of sweep `s`, one (nβ, nr) array per node (flat C order)."""
    return s.read("labels").reshape(-1, s.axis("beta_r").size, s.axis("r").size)


def sweep_envelopes(s, k: int = DEFAULT_K, labels=None) -> list[Envelope]:
    """The inscribed envelope (at most `k` half-planes) of each node of sweep `s` (flat C order):
    from its labels (`node_labels(s)`, read unless given) and stored stable intervals, its
    fraction of the stored area."""
    axes = (s.axis("beta_r"), s.axis("r"))
    labels = node_labels(s) if labels is None else labels
    intervals = np.stack([s.read("interval_lo"), s.read("interval_hi")], axis=-1)
    intervals = intervals.reshape(labels.shape[0], axes[0].size, -1, 2)
    area = s.read("area").reshape(-1)
    return [inscribed(labels[i], axes, intervals[i], k, float(area[i]))
            for i in range(labels.shape[0])]


def comparison(envelope: Envelope, labels, axes) -> dict:
    """On one node's grid (`labels` (nβ, nr), `axes`), by grid-point counts: `missed` the share
    of the stable points outside `envelope`, `outside` the share of its grid points that are not
    stable (None: it holds no grid point), and the counts `stable`, `inside`, `inside_stable`."""
    stable = np.asarray(labels) >= 0
    beta_r, r = np.meshgrid(*axes, indexing="ij")
    inside = envelope.contains(beta_r, r)
    n_stable, n_inside, both = int(stable.sum()), int(inside.sum()), int((inside & stable).sum())
    return {"missed": (n_stable - both) / n_stable if n_stable else None,
            "outside": (n_inside - both) / n_inside if n_inside else None,
            "stable": n_stable, "inside": n_inside, "inside_stable": both}


def sweep_names(atlas, sweeps=None) -> list[str]:
    """The `sweeps` named (in the atlas's order; default all); AtlasError naming an unknown one."""
    unknown = [n for n in sweeps or () if n not in atlas.sweeps]
    if unknown:
        raise AtlasError(f"{atlas.path}: no sweep {unknown[0]!r}; it has {', '.join(atlas.sweeps)}")
    return [n for n in atlas.sweeps if sweeps is None or n in sweeps]


def read_json(data: dict) -> dict[str, list[tuple[Envelope, Envelope]]]:
    """Sweep → per node (inscribed, hand-built) `Envelope`s of an `atlas_json` object."""
    if data.get("format") != JSON_FORMAT:
        raise ValueError(f"not a {JSON_FORMAT} document (format {data.get('format')!r})")
    return {name: [(Envelope.from_json(e["envelope"]),
                    None if e["handling"] is None else Envelope.from_json(e["handling"]))
                   for e in entries] for name, entries in data["sweeps"].items()}


def _spread(values) -> dict | None:
    values = [v for v in values if v is not None]
    if not values:
        return None
    return {"median": float(np.median(values)), "min": float(np.min(values)),
            "max": float(np.max(values))}


def summary(data: dict) -> dict:
    """Per sweep of an `atlas_json` object, over its nodes with a stable grid point: `nodes`,
    `stable_nodes`, and the median, min and max of the inscribed envelope's area `fraction`, of
    the share of the stable points the hand-built envelope `missed` and of the share of its grid
    points `outside` the stable set (None: no such node)."""
    out = {}
    for name, entries in data["sweeps"].items():
        stable = [e for e in entries if not e["envelope"]["empty"]]
        out[name] = {"nodes": len(entries), "stable_nodes": len(stable),
                     "fraction": _spread(e["envelope"]["fraction"] for e in stable),
                     "missed": _spread((e["comparison"] or {}).get("missed") for e in stable),
                     "outside": _spread((e["comparison"] or {}).get("outside") for e in stable)}
    return out


def summary_lines(data: dict) -> list[str]:
    """`summary` as text, one line per sweep (percent: median [min, max])."""
    show = lambda d: "-" if d is None else \
        f"{100 * d['median']:.0f} % [{100 * d['min']:.0f}, {100 * d['max']:.0f}]"
    lines = [f"envelopes of at most {data['k']} half-planes; per sweep over its stable nodes, "
             "median [min, max]:"]
    for name, s in summary(data).items():
        lines.append(f"  {name}: {s['stable_nodes']}/{s['nodes']} nodes stable; inscribed area "
                     f"{show(s['fraction'])} of the stable area; Beal–Gerdes misses "
                     f"{show(s['missed'])} of the stable points, {show(s['outside'])} of its "
                     "points are not stable")
    return lines
