"""The pendulum turn relabelled with the v̇_x term of β̇_r (docs/paper.md §10, counterfactual C1).

Runs `manoeuvre.compare` on the paper's car with the integrating labeller
(`equilibrium_labeler`, cheaper to compile than the region engine), then labels the same instants
again with `Condition.vx_dot` = a_x + r v_y of each instant (`manoeuvre.with_vx_dot`), and prints
as JSON, per driver: how many labelled instants change label and how, and the term's size
|sin β_r cos β_r v̇_x/v_x| (rad/s) in the slide (|β_r| ≥ 10°) and under braking (v̇_x < −1 m/s²).

Usage: python scripts/vx_dot_counterfactual.py [LABEL_EVERY]   (output samples of 10 ms; 10 by
default, 5 = notebook 05's full size; about 4 min)
"""

from __future__ import annotations

import json
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from pendjax.conventions import Label  # noqa: E402
from pendjax.manoeuvre import (  # noqa: E402
    compare, equilibrium_labeler, paper_twotrack, rear_slip_model, with_vx_dot)


def stretch(mask, term, r, vx_dot, changed):
    """The term's size and the label changes over the instants of `mask` (None if it has none)."""
    if not mask.any():
        return None
    return {"n": int(mask.sum()), "term_max": float(np.abs(term[mask]).max()),
            "term_median": float(np.median(np.abs(term[mask]))),
            "r_median": float(np.median(r[mask])), "vx_dot_min": float(vx_dot[mask].min()),
            "changed": int(changed[mask].sum())}


def main(every: int) -> dict:
    start = time.time()
    model = paper_twotrack()
    labeler = equilibrium_labeler(rear_slip_model(model))
    out = {"label_every": every}
    for run in compare(model, labeler=labeler, label_every=every):
        cond = with_vx_dot(run)
        x = np.asarray(run.label_states)
        old, new = np.asarray(run.labels), np.asarray(labeler(jnp.asarray(x), cond))
        vx_dot, vx = np.asarray(cond.vx_dot), np.asarray(cond.vx)
        term = -np.sin(x[:, 0]) * np.cos(x[:, 0]) * vx_dot / vx
        changed = old != new
        moves: dict[str, int] = {}
        for a, b in zip(old[changed], new[changed]):
            key = f"{Label(int(a)).name}->{Label(int(b)).name}"
            moves[key] = moves.get(key, 0) + 1
        count = lambda lab: {Label(int(k)).name: int((lab == k).sum()) for k in np.unique(lab)}
        out[run.name] = {
            "n": len(old), "changed": int(changed.sum()), "moves": moves,
            "without": count(old), "with": count(new), "term_max": float(np.abs(term).max()),
            "slide": stretch(np.abs(x[:, 0]) >= np.radians(10), term, np.abs(x[:, 1]), vx_dot, changed),
            "braking": stretch(vx_dot < -1.0, term, np.abs(x[:, 1]), vx_dot, changed)}
    out["seconds"] = round(time.time() - start)
    return out


if __name__ == "__main__":
    print(json.dumps(main(int(sys.argv[1]) if len(sys.argv) > 1 else 10), indent=1))
