"""UNDECIDED points: the extended horizon decides what the plain one leaves open (without
changing any decided label), and what stays undecided is counted with the reason, on planar
fields whose undecided points are known: a saddle's stable manifold, a stable limit cycle, a
weakly damped focus."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import pendjax as pj
from pendjax.dynamics import AbstractModel
from pendjax.fastmath import EXACT

from helpers import model_a

GRID64 = pj.StateGrid(beta_r=(-0.5, 0.5, 64), r=(-1.5, 1.5, 64))
GRID33 = pj.StateGrid(beta_r=(-0.5, 0.5, 33), r=(-1.5, 1.5, 33))


def test_extended_horizon_decides_what_the_short_one_left_undecided():
    cond = pj.Condition(delta=jnp.array([0.0, 0.02]))
    model = model_a()
    grid_opts = pj.RegionOptions(method="grid", precision="float64")
    short = pj.stable_region(model, cond, GRID64, options=grid_opts.replace(
        horizon=(1e-3, 0.5, 0.5), extend=1))
    long = pj.stable_region(model, cond, GRID64, options=grid_opts.replace(horizon=(1e-3, 0.5, 0.5)))
    plain = pj.stable_region(model, cond, GRID64, options=grid_opts.replace(extend=1))
    s, lg, p = (np.asarray(r.labels) for r in (short, long, plain))
    decided = s != pj.UNDECIDED
    assert 0.05 < 1 - decided.mean() < 0.9
    # a decided label is the same at any longer horizon (the integration is the same up to it)
    np.testing.assert_array_equal(lg[decided], s[decided])
    # 64 × 0.5 s decides every point, as the plain horizon (20/λ_slow s) does
    assert int(np.asarray(long.summary.counts)[:, 2].sum()) == 0
    np.testing.assert_array_equal(lg, p)


class PlaneField(AbstractModel):
    """A planar test field about c in window-scaled coordinates (u, w) = (β_r − c_β, (r − c_r)/3).

    `kind` (static): "saddle" u' = u, w' = −w (its stable manifold is the column u = 0);
    "cycle" the Hopf normal form u' = u(1 − ρ⁻²q) − w, w' = w(1 − ρ⁻²q) + u, q = u² + w²
    (an unstable focus inside a stable cycle of radius ρ); "focus" u' = −εu − w, w' = u − εw.
    """

    c: jnp.ndarray
    kind: str = eqx.field(static=True)
    rho: float = 0.3
    eps: float = 0.005

    def rhs(self, x, cond, math=EXACT):
        u, w = x[..., 0] - self.c[0], (x[..., 1] - self.c[1]) / 3.0
        if self.kind == "saddle":
            du, dw = u, -w
        elif self.kind == "cycle":
            g = 1.0 - (u * u + w * w) / self.rho ** 2
            du, dw = u * g - w, w * g + u
        else:
            du, dw = -self.eps * u - w, u - self.eps * w
        return jnp.stack([du, 3.0 * dw], axis=-1)

    def equilibrium_curve(self, beta_r, cond, math=EXACT):
        return jnp.stack([beta_r, self.c[1] + 3.0 * (beta_r - self.c[0])], axis=-1)

    def check_condition(self, cond):
        pass


def _undecided(kind):
    b, r = GRID33.axes()
    model = PlaneField(c=jnp.array([b[16], r[16]]), kind=kind)
    opts = pj.RegionOptions(grid=GRID33, precision="float64", extend=1)
    region = pj.stable_region(model, pj.Condition(), options=opts)
    labels, reasons = np.asarray(region.labels), np.asarray(region.stats.reasons)
    assert reasons.sum() == (labels == pj.UNDECIDED).sum()
    return labels == pj.UNDECIDED, dict(zip(pj.region.REASON_ORDER, reasons.tolist()))


def test_points_on_a_saddles_stable_manifold_are_undecided_near_the_saddle():
    undecided, reasons = _undecided("saddle")
    cols = np.flatnonzero(undecided.any(1))
    assert cols.tolist() == [16] and undecided[16].all()          # the column u = 0, no more
    assert reasons == {"saddle": 33, "slow": 0, "cycle": 0}


def test_points_on_their_way_to_a_stable_cycle_are_undecided_as_cycle():
    undecided, reasons = _undecided("cycle")
    assert undecided.all()                                      # no point converges or escapes
    assert reasons["cycle"] == GRID33.size - 1                  # the unstable focus itself creeps
    assert reasons["slow"] == 1 and reasons["saddle"] == 0


def test_points_spiralling_into_a_weakly_damped_focus_are_undecided_as_slow():
    undecided, reasons = _undecided("focus")
    assert 0.5 < undecided.mean() < 1.0                         # the focus' neighbourhood converges
    assert reasons["slow"] == undecided.sum()
