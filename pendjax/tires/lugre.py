"""Hybrid physical/dynamic (distributed LuGre) tire in steady state, 1-D and 2-D.

The contact patch (length L, coordinate ζ from the leading edge, parabolic pressure) is split into
an adhesion region [0, ζ_c] where the bristle deformation is the steady state of the distributed
LuGre model and a sliding region (ζ_c, L] where the stress is the Stribeck friction g(v_r) times the
pressure (docs/paper.md §3.3 partition (8), §3.4 combined slip). Optional load dependence
(docs/paper.md §3.6): a patch length growing with the normal load, L(F_n) = L (F_n/F_n0)^q, and
a linear friction load sensitivity of μ_s and μ_c. Units: ζ, L, z in m; σ0 in 1/m; σ2 in s/m;
v in m/s; forces in N.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._validate import check, check_physical
from ..fastmath import EXACT
from .base import AbstractTire, safe_norm
from .slope import alpha_slope_forces

NOMINAL_LOAD = 2000.0 * 9.81 / 4.0
"""N, the default F_n0: a quarter of the 2000 kg substitute Explorer's weight (4905 N)."""

_STRIBECK_CLAMP = 700.0  # exp(−700) ≈ 1e-304: the Stribeck bump is gone; keeps exp finite


# -- the ingredients -------------------------------------------------------------------------------


def _series_or_direct(a, coeffs, direct, small=0.5):
    """`direct(a)` for a ≥ small, its Taylor series Σ coeffs[k] a^k below (double-where, so the
    cancellation of the closed forms near 0 never reaches the value or its gradient)."""
    near = a < small
    a_series = jnp.where(near, a, 0.0)
    acc = jnp.zeros_like(a_series) + coeffs[-1]
    for c in coeffs[-2::-1]:
        acc = acc * a_series + c
    return jnp.where(near, acc, direct(jnp.where(near, 1.0, a)))


# Φ(a) = Σ_{n≥3} 6 (−1)^(n+1) (n−2) a^(n−3)/n!;  χ(a) = Σ_{k≥0} (−a)^k/(k+2)!.
_PHI_SERIES = tuple(6.0 * (-1.0) ** (n + 1) * (n - 2) / float(np.prod(np.arange(1, n + 1)))
                    for n in range(3, 17))
_CHI_SERIES = tuple((-1.0) ** k / float(np.prod(np.arange(1, k + 3))) for k in range(14))


def stribeck(speed, mu_s, mu_c, v_s, exponent=0.5, math=EXACT):
    """Stribeck friction g(v) = μ_c + (μ_s − μ_c)·exp(−|v/v_s|^δ), dimensionless.

    **Arguments:**
    - `speed`: slip speed |v_r| (m/s; the sign is ignored).
    - `mu_s`, `mu_c`: static and Coulomb friction coefficients; `v_s`: Stribeck speed (m/s);
      `exponent`: δ (Canudas-de-Wit et al. 2003 use 1/2).

    The cusp of |v/v_s|^δ at v = 0 (infinite slope for δ < 1) is given slope 0 there, so gradients
    stay finite; the tire forces multiply g by terms of order s² near zero slip, so their
    derivatives are the true ones.
    """
    x = jnp.abs(speed) / v_s
    pos = x > 0
    power = jnp.where(pos, jnp.power(jnp.where(pos, x, 1.0), exponent), 0.0)
    return mu_c + (mu_s - mu_c) * math.exp(-jnp.minimum(power, _STRIBECK_CLAMP))


def phi_parabolic(a, math=EXACT):
    """Φ(a) = (6/a³)[a − 2 + (a + 2) e^{−a}], the parabolic-load factor of the plain CdW model.

    The steady state of the distributed LuGre model over a parabolic pressure is
    F/F_n = sgn(v_r)·g·[1 − Φ(a)] + σ2 v_r with a = σ0 L |s|/g (docs/paper.md §3.2).
    Φ(0) = 1, Φ ≈ 1 − a/2 near 0 (Taylor series below a = 0.5), Φ → 0 as a → ∞. `a` ≥ 0.
    """
    a = jnp.asarray(a)
    return _series_or_direct(
        a, _PHI_SERIES, lambda b: 6.0 / b**3 * (b - 2.0 + (b + 2.0) * math.exp(-b)))


def _one_minus_phi_over_a(a, math):
    """(1 − Φ(a))/a, smooth at a = 0 (value 1/2): F_CdW = F_n σ0 L s (1 − Φ)/a for any sign of s."""
    return _series_or_direct(
        a, tuple(-c for c in _PHI_SERIES[1:]), lambda b: (1.0 - phi_parabolic(b, math)) / b)


def _chi(a, math):
    """χ(a) = (a − 1 + e^{−a})/a², χ(0) = 1/2: ζ_c − Z(1 − e^{−ζ_c/Z}) = ζ_c·a·χ(a), a = ζ_c/Z."""
    return _series_or_direct(a, _CHI_SERIES, lambda b: (b - 1.0 + math.exp(-b)) / (b * b))


# χ'(a) = Σ_{k≥1} k (−a)^(k−1) (−1)/(k+2)!: the derivative of the series of χ, term by term
_CHI_SLOPE_SERIES = tuple(k * c for k, c in enumerate(_CHI_SERIES))[1:]


def _chi_slope(a):
    """χ'(a) = (2 − a − (a + 2) e^{−a})/a³, χ'(0) = −1/6 (the same double-where series below 0.5)."""
    return _series_or_direct(
        a, _CHI_SLOPE_SERIES, lambda b: (2.0 - b - (b + 2.0) * jnp.exp(-b)) / (b * b * b))


def _sliding_share(c):
    """1 − P(c) = 1 − 3c² + 2c³ = (1 − c)²(1 + 2c): the load fraction on the sliding region."""
    return (1.0 - c) ** 2 * (1.0 + 2.0 * c)


class _PatchState(NamedTuple):
    """Everything along the patch that the force, ζ_c and z(ζ) share (see `HybridLuGre`)."""

    w: tuple  # slip velocity (v_rx, v_ry) divided by max(R_w ω, u), dimensionless
    Ln: jax.Array  # the patch length L(F_n) at this load, m
    rho: jax.Array  # R_w ω / max(R_w ω, u); 1 for s ≥ 0, 1 + s for s < 0 (0 locked)
    q: jax.Array  # u / max(R_w ω, u); 1 for s ≤ 0, 1 − s for s > 0 (0 at s = 1)
    w_norm: jax.Array  # ‖w‖
    g: jax.Array  # Stribeck friction at ‖v_r‖, times the load factor k(F_n)
    adhesion: jax.Array  # bool: θ_s < 1, the patch has an adhesion region
    rho_a: jax.Array  # rho where adhesion (> 0 there), else 1 (guarded divisor)
    c: jax.Array  # ζ_c / L(F_n)
    tan_alpha: jax.Array  # tan α
    speed: jax.Array  # ‖v_r‖ where q > 0 (else 0), m/s
    shear: jax.Array  # ‖(σ0x w_x, σ0y w_y)‖, 1/m
    limit_a: jax.Array  # 4 k μ_s F_n ρ where adhesion, else 1 (guarded divisor), N


# -- the tire --------------------------------------------------------------------------------------


class HybridLuGre(AbstractTire):
    """The paper's hybrid physical/dynamic tire (Yi et al. 2012, model [16]), steady state.

    **Arguments** (defaults: the dry-asphalt substitute set of docs/paper.md §4; each within its
    physical range, `pendjax._validate.PHYSICAL_BOUNDS`: σ0 in (0, 1e+06] 1/m, σ2 in [0, 1000]
    s/m, μ in (0, 5], v_s in (0, 1000] m/s, lengths in [0.001, 100] m, F_n0 in (0, 1e+07] N,
    the Stribeck exponent in (0, 10]):
    - `sigma0x`, `sigma0y`: normalised bristle stiffness σ0 along x and y, 1/m (150, 100).
    - `sigma2x`, `sigma2y`: normalised viscous (sliding) damping σ2, s/m (0, 0). σ1 has no
      steady-state effect and is not a parameter.
    - `mu_s`, `mu_c`: static and Coulomb friction (1.2, 0.8); `v_s`: Stribeck speed, m/s (3.1);
      `stribeck_exponent`: δ of `stribeck` (0.5).
    - `L`: patch length at the nominal load, m (0.20); `W`: patch width, m (0.235; recorded, no
      steady-state effect).
    - `Fn0`: nominal load at which σ0 and L hold, N (default `NOMINAL_LOAD` = 2000·9.81/4 =
      4905 N).
    - `patch_exponent`: q of the load-dependent patch length L(F_n) = L (F_n/F_n0)^q, in [0, 1]
      (0: the patch does not change with load, the reconstruction's (8); 1/2: its optional
      refinement, docs/paper.md §3.6).
    - `mu_load`: p_μ, the friction load sensitivity: μ_s and μ_c are multiplied by
      k(F_n) = 1 + p_μ (F_n − F_n0)/F_n0 (the Magic Formula's p_Dy2 form), in (−1, 1); 0 (default):
      none. k is floored at 0.05 for loads far above F_n0.

    **Model** (docs/paper.md §3.2–3.4, §3.6). With L_n = L(F_n), parabolic pressure
    f_n(ζ) = (6F_n/L_n)(ζ/L_n)(1 − ζ/L_n); tread stiffness k_b,i = σ0i f_ref with
    f_ref = 3F_n0/(2L), fixed (the physical tread stiffness does not change with load);
    κ(ζ) = f_n(ζ)/f_ref. With s_i = v_ri/|R_w ω|, Z_i = |R_w ω| g/(σ0i ‖v_r‖) and
    g = k(F_n)·`stribeck`(‖v_r‖):

        θ_s = (L_n²/L) F_n0 ‖(σ0x s_x, σ0y s_y)‖ / (4 k μ_s F_n),    ζ_c = L_n max(0, 1 − θ_s)
        F_i = (v_ri/‖v_r‖) g {f_ref [ζ_c − Z_i(1 − e^{−ζ_c/Z_i})] + F_n [1 − P(ζ_c/L_n)]}
              + σ2i v_ri F_n

    with P(c) = 3c² − 2c³. Adhesion region: z_i = (v_ri/‖v_r‖)(g/σ0i)(1 − e^{−ζ/Z_i}); sliding
    region: z_i = (v_ri/‖v_r‖)(g/σ0i) κ(ζ), which is 0 at the trailing edge ζ = L_n.
    Small-slip stiffnesses: C_s = dF_x/ds = (3/4) σ0x L F_n0 (F_n/F_n0)^{2q} and
    C_α = dF_y/dα = (3/4) σ0y L F_n0 (F_n/F_n0)^{2q}: independent of F_n for q = 0, proportional
    to F_n for q = 1/2 (as in the distributed LuGre model, whose σ0 is per unit normal load).
    Full sliding from θ_s = 1, i.e. |s*| = 4 k μ_s F_n L/(σ0x F_n0 L_n²) at α = 0 (load-independent
    up to k for q = 1/2). Locked wheel: F = g(‖v_r‖) F_n along v_r.

    **Kinematics** (the §3.5 recipe). `vx` is the wheel centre's speed u along the wheel plane and
    `slip` the signed ratio s = (R_w ω − u)/max(R_w ω, u) of docs/model.md §1, so
    R_w ω = u/(1 − s) for s ≥ 0 and R_w ω = (1 + s) u for s < 0, and the relative velocity is
    v_rx = R_w ω − u, v_ry = u tan α. The forces are computed from w = v_r/max(R_w ω, u) =
    (s, (1 − max(s, 0)) tan α) and ρ = R_w ω/max(R_w ω, u) = 1 + min(s, 0), so they are finite at
    s = ±1: at s = −1 (ω = 0) the patch slides; at s = 1 (R_w ω → ∞) g takes its limit μ_c, and
    the viscous term σ2 v_r, which grows without bound as s → 1 when σ2 > 0, is taken as 0 there.

    Example:
        >>> tire = HybridLuGre()
        >>> Fx, Fy = tire.forces(0.05, -0.1, 4905.0, 25.0)
    """

    sigma0x: jax.Array | float = 150.0
    sigma0y: jax.Array | float = 100.0
    sigma2x: jax.Array | float = 0.0
    sigma2y: jax.Array | float = 0.0
    mu_s: jax.Array | float = 1.2
    mu_c: jax.Array | float = 0.8
    v_s: jax.Array | float = 3.1
    L: jax.Array | float = 0.20
    W: jax.Array | float = 0.235
    Fn0: jax.Array | float = NOMINAL_LOAD
    stribeck_exponent: jax.Array | float = 0.5
    patch_exponent: jax.Array | float = 0.0
    mu_load: jax.Array | float = 0.0
    QUANTITIES: ClassVar = MappingProxyType({
        "sigma0x": "bristle_stiffness", "sigma0y": "bristle_stiffness",
        "sigma2x": "bristle_damping", "sigma2y": "bristle_damping", "mu_s": "friction",
        "mu_c": "friction", "v_s": "slip_speed", "L": "length", "W": "length", "Fn0": "load",
        "stribeck_exponent": "exponent"})

    def __check_init__(self):
        for name, ok, allowed in (
            ("sigma0x", lambda a: a > 0, "> 0 1/m"),
            ("sigma0y", lambda a: a > 0, "> 0 1/m"),
            ("sigma2x", lambda a: a >= 0, ">= 0 s/m"),
            ("sigma2y", lambda a: a >= 0, ">= 0 s/m"),
            ("mu_s", lambda a: a > 0, "> 0"),
            ("mu_c", lambda a: a > 0, "> 0"),
            ("v_s", lambda a: a > 0, "> 0 m/s"),
            ("L", lambda a: a > 0, "> 0 m"),
            ("W", lambda a: a > 0, "> 0 m"),
            ("Fn0", lambda a: a > 0, "> 0 N"),
            ("stribeck_exponent", lambda a: a > 0, "> 0"),
            ("patch_exponent", lambda a: (a >= 0) & (a <= 1), "in [0, 1]"),
            ("mu_load", lambda a: (a > -1) & (a < 1), "in (-1, 1)"),
        ):
            check("HybridLuGre", name, getattr(self, name), ok, allowed)
        check_physical("HybridLuGre", self, self.QUANTITIES)

    # -- shared kinematics and partition ----------------------------------------------------------

    def g(self, speed, math=EXACT):
        """Stribeck friction g at slip speed `speed` (m/s) with this tire's parameters (at the
        nominal load; the forces multiply it by `friction_scale`)."""
        return stribeck(speed, self.mu_s, self.mu_c, self.v_s, self.stribeck_exponent, math)

    def patch_length(self, Fz):
        """L(F_n) = L (F_n/F_n0)^q, the patch length at normal load `Fz` (N), m; L at F_n0 and
        for q = 0, 0 at F_n = 0 when q > 0."""
        ratio = jnp.asarray(Fz) / self.Fn0
        pos = ratio > 0
        q = jnp.asarray(self.patch_exponent)
        power = jnp.power(jnp.where(pos, ratio, 1.0), q)
        return self.L * jnp.where(pos, power, jnp.where(q == 0, 1.0, 0.0))

    def friction_scale(self, Fz):
        """k(F_n) = max(1 + p_μ (F_n − F_n0)/F_n0, 0.05): the factor of μ_s and μ_c at load `Fz`
        (N), dimensionless; 1 for p_μ = `mu_load` = 0."""
        return jnp.maximum(1.0 + self.mu_load * (jnp.asarray(Fz) / self.Fn0 - 1.0), 0.05)

    def _state(self, alpha, slip, Fz, vx, math) -> _PatchState:
        slip = jnp.asarray(slip)
        s_pos = jnp.where(slip > 0, slip, 0.0)
        rho = 1.0 + jnp.where(slip < 0, slip, 0.0)
        q = 1.0 - s_pos
        tan_alpha = math.tan(alpha)
        w = (slip, q * tan_alpha)
        w_norm = safe_norm(w[0] * w[0] + w[1] * w[1], math)
        finite = q > 0
        speed = jnp.where(finite, vx * w_norm / jnp.where(finite, q, 1.0), 0.0)  # u ‖w‖ / q
        k = self.friction_scale(Fz)
        g = k * jnp.where(finite, self.g(speed, math), self.mu_c)
        Ln = self.patch_length(Fz)
        sx, sy = self.sigma0x * w[0], self.sigma0y * w[1]
        # θ_s·4 k μ_s F_n ρ (the brush partition with k_b = σ0 f_ref over the patch of length L_n)
        shear = safe_norm(sx * sx + sy * sy, math)
        stiff = Ln * Ln / self.L * self.Fn0 * shear
        limit = 4.0 * k * self.mu_s * Fz * rho
        adhesion = stiff < limit
        rho_a = jnp.where(adhesion, rho, 1.0)
        limit_a = jnp.where(adhesion, limit, 1.0)
        c = jnp.where(adhesion, 1.0 - stiff / limit_a, 0.0)
        return _PatchState(w, Ln, rho, q, w_norm, g, adhesion, rho_a, c, tan_alpha, speed, shear,
                           limit_a)

    def _direction(self, st: _PatchState):
        """v_r/‖v_r‖ (0 at zero slip)."""
        moving = st.w_norm > 0
        inv = jnp.where(moving, 1.0 / jnp.where(moving, st.w_norm, 1.0), 0.0)
        return st.w[0] * inv, st.w[1] * inv

    def _viscous(self, st: _PatchState, w_i, sigma2, Fz, vx):
        """σ2 v_ri F_n, with v_ri = u w_i / q (taken as 0 at q = 0, i.e. s = 1)."""
        finite = st.q > 0
        return jnp.where(finite, sigma2 * vx * w_i / jnp.where(finite, st.q, 1.0), 0.0) * Fz

    def _adhesion_force(self, st: _PatchState, s_i, sigma0, math, parts: bool = False):
        """∫_0^{ζ_c} k_b z_i dζ = (3/2) σ0i (L_n²/L) F_n0 s_i c² χ(ζ_c/Z_i) (0 without adhesion);
        with `parts`, (that, a = ζ_c/Z_i, χ(a))."""
        a = sigma0 * st.w_norm * st.Ln * st.c / (st.g * st.rho_a)  # ζ_c / Z_i
        chi = _chi(a, math)
        adh = jnp.where(st.adhesion,
                        1.5 * sigma0 * st.Ln * st.Ln / self.L * self.Fn0 * s_i * st.c**2 * chi, 0.0)
        return (adh, a, chi) if parts else adh

    # -- forces -----------------------------------------------------------------------------------

    def forces(self, alpha, slip, Fz, vx, math=EXACT):
        """(F_x, F_y) of one tire, N, in the wheel-plane frame (docs/paper.md §3.4).

        **Arguments:** `alpha` slip angle (rad, |α| < π/2), `slip` signed slip ratio in [−1, 1],
        `Fz` normal load F_n (N, ≥ 0), `vx` wheel forward speed u (m/s, > 0), `math` the
        elementary-function namespace. With `EXACT` (the default) the derivative along α is the
        closed form of `forces_and_alpha_slope` (`pendjax.tires.slope`).
        """
        if math is EXACT:
            return _exact_forces(self, alpha, slip, Fz, vx)
        return self._forces(alpha, slip, Fz, vx, math)

    def _forces(self, alpha, slip, Fz, vx, math=EXACT):
        st = self._state(alpha, slip, Fz, vx, math)
        return self._force_pair(st, Fz, vx, math)[0]

    def _force_pair(self, st: _PatchState, Fz, vx, math, slope: bool = False):
        """((F_x, F_y), the α-slope pieces (None unless `slope`)) from the patch state."""
        nx, ny = self._direction(st)
        share = _sliding_share(st.c)
        sliding = Fz * st.g * share
        out, parts = [], []
        for w_i, n_i, sigma0, sigma2 in ((st.w[0], nx, self.sigma0x, self.sigma2x),
                                         (st.w[1], ny, self.sigma0y, self.sigma2y)):
            adh, a, chi = self._adhesion_force(st, w_i / st.rho_a, sigma0, math, parts=True)
            out.append(adh + n_i * sliding + self._viscous(st, w_i, sigma2, Fz, vx))
            parts.append((a, chi))
        return (out[0], out[1]), ((nx, ny), share, parts) if slope else None

    def forces_and_alpha_slope(self, alpha, slip, Fz, vx):
        """((F_x, F_y), (∂F_x/∂α, ∂F_y/∂α)): the forces (N, exact functions) and their
        derivatives along the slip angle (N/rad) in closed form, on the forces' intermediates.

        With t = tan α, w_y = q t, ẇ_y = q (1 + t²) and ˙ the derivative along α:
        ‖w‖˙ = w_y ẇ_y/‖w‖, ‖v_r‖˙ = u ‖w‖˙/q, ġ = k g_s'(‖v_r‖) ‖v_r‖˙ (g_s' = 0 at zero slip
        speed and where the Stribeck bump is clamped), ċ = −(L_n²/L) F_n0 σ0y² w_y ẇ_y
        /(‖σ0 w‖ 4 k μ_s F_n ρ), and with a_i = σ0i ‖w‖ L_n c/(g ρ), the adhesion force
        A_i = (3/2) σ0i (L_n²/L) F_n0 (w_i/ρ) c² χ(a_i) gives
        Ȧ_i = (3/2) σ0i (L_n²/L) F_n0 [(ẇ_i/ρ) c² χ + (w_i/ρ)(2cċ χ + c² χ'(a_i) ȧ_i)]; the
        sliding force F_n g (1 − P(c)) has (1 − P)˙ = −6c(1 − c)ċ, the direction n = w/‖w‖
        ṅ = ẇ/‖w‖ − w ‖w‖˙/‖w‖², the viscous term σ2i u ẇ_i F_n/q.
        """
        st = self._state(alpha, slip, Fz, vx, EXACT)
        value, ((nx, ny), share, parts) = self._force_pair(st, Fz, vx, EXACT, slope=True)
        finite, moving = st.q > 0, st.w_norm > 0
        dwy = st.q * (1.0 + st.tan_alpha * st.tan_alpha)
        inv = jnp.where(moving, 1.0 / jnp.where(moving, st.w_norm, 1.0), 0.0)
        dwn = st.w[1] * dwy * inv
        dspeed = jnp.where(finite, vx * dwn / jnp.where(finite, st.q, 1.0), 0.0)
        dg = self.friction_scale(Fz) * self._stribeck_slope(st.speed) * dspeed
        sheared = st.shear > 0
        dstiff = (st.Ln * st.Ln / self.L * self.Fn0 * self.sigma0y * self.sigma0y * st.w[1] * dwy
                  / jnp.where(sheared, st.shear, 1.0))
        dc = jnp.where(st.adhesion & sheared, -dstiff / st.limit_a, 0.0)
        dsliding = Fz * (dg * share - st.g * 6.0 * st.c * (1.0 - st.c) * dc)
        out = []
        for i, (n_i, sigma0) in enumerate(((nx, self.sigma0x), (ny, self.sigma0y))):
            a, chi = parts[i]
            s_i = st.w[i] / st.rho_a
            da = (sigma0 * st.Ln * (dwn * st.c + st.w_norm * dc) / st.rho_a - a * dg) / st.g
            dadh = s_i * st.c * (2.0 * dc * chi + st.c * _chi_slope(a) * da)
            dn = -st.w[i] * inv * inv * dwn
            dvisc = 0.0
            if i == 1:
                dadh = dadh + dwy / st.rho_a * st.c * st.c * chi
                dn = dn + dwy * inv
                dvisc = jnp.where(finite, self.sigma2y * vx * dwy / jnp.where(finite, st.q, 1.0),
                                  0.0) * Fz
            dadh = jnp.where(st.adhesion, 1.5 * sigma0 * st.Ln * st.Ln / self.L * self.Fn0 * dadh,
                             0.0)
            out.append(dadh + dn * Fz * st.g * share + n_i * dsliding + dvisc)
        return value, (out[0], out[1])

    def _stribeck_slope(self, speed):
        """dg/d‖v_r‖ of `stribeck` at `speed` ≥ 0 (s/m), 0 at 0 and where the bump is clamped."""
        x = speed / self.v_s
        pos = x > 0
        xs = jnp.where(pos, x, 1.0)
        power = jnp.power(xs, self.stribeck_exponent)
        live = pos & (power < _STRIBECK_CLAMP)
        return jnp.where(live, -(self.mu_s - self.mu_c) * jnp.exp(-jnp.where(live, power, 0.0))
                         * self.stribeck_exponent * power / xs / self.v_s, 0.0)

    def longitudinal(self, slip, Fz, vx, math=EXACT):
        """The 1-D steady state (8), F_x at α = 0 (N), written in the paper's 1-D variables.

        With s_p = v_r/|R_w ω| (= s for s ≥ 0, s/(1 + s) for s < 0), Z = g/(σ0x |s_p|), the
        patch length L_n = `patch_length`(F_n), g including the load factor k(F_n),
        θ_s = σ0x (L_n²/L) |s_p| F_n0/(4 k μ_s F_n), ζ_c = L_n max(0, 1 − θ_s), c = ζ_c/L_n:

            F_x = sgn(v_r) g {f_ref [ζ_c − Z(1 − e^{−ζ_c/Z})] + F_n (1 − 3c² + 2c³)} + σ2x v_r F_n.
        """
        slip = jnp.asarray(slip)
        braking = slip < 0
        rho = jnp.where(braking, 1.0 + slip, 1.0)  # R_w ω / max(R_w ω, u)
        q = jnp.where(braking, 1.0, 1.0 - slip)  # u / max(R_w ω, u)
        finite = q > 0
        v_r = vx * slip / jnp.where(finite, q, 1.0)
        k = self.friction_scale(Fz)
        g = k * jnp.where(finite, self.g(jnp.where(finite, v_r, 0.0), math), self.mu_c)
        Ln = self.patch_length(Fz)
        theta_num = self.sigma0x * Ln * Ln / self.L * self.Fn0 * jnp.abs(slip)
        theta_den = 4.0 * k * self.mu_s * Fz * rho
        stick = theta_num < theta_den
        c = jnp.where(stick, 1.0 - theta_num / jnp.where(stick, theta_den, 1.0), 0.0)
        s_p = slip / jnp.where(stick, rho, 1.0)
        f_ref_zc2 = 1.5 * self.Fn0 * Ln * Ln / self.L * c**2  # f_ref ζ_c², N·m
        a = self.sigma0x * jnp.abs(s_p) * Ln * c / g  # ζ_c / Z
        adhesion = jnp.where(stick, f_ref_zc2 * self.sigma0x * s_p * _chi(a, math), 0.0)
        sliding = jnp.sign(slip) * g * Fz * _sliding_share(c)
        return adhesion + sliding + jnp.where(finite, self.sigma2x * v_r, 0.0) * Fz

    def cdw_longitudinal(self, slip, Fz, vx, math=EXACT):
        """The plain distributed LuGre (Canudas-de-Wit) steady state over a parabolic load, N.

        F = sgn(v_r) g F_n [1 − Φ(a)] + σ2x v_r F_n with a = σ0x L_n |s_p|/g (`phi_parabolic`;
        L_n = `patch_length`(F_n), g including the load factor k(F_n)): no adhesion/sliding
        partition, so the deformation at the trailing edge is not zero. For comparison with the
        hybrid `longitudinal`.
        """
        slip = jnp.asarray(slip)
        braking = slip < 0
        rho = jnp.where(braking, 1.0 + slip, 1.0)
        q = jnp.where(braking, 1.0, 1.0 - slip)
        finite = q > 0
        v_r = vx * slip / jnp.where(finite, q, 1.0)
        k = self.friction_scale(Fz)
        g = k * jnp.where(finite, self.g(jnp.where(finite, v_r, 0.0), math), self.mu_c)
        rolling = rho > 0
        s_p = slip / jnp.where(rolling, rho, 1.0)
        a = self.sigma0x * self.patch_length(Fz) * jnp.abs(s_p) / g
        F = jnp.where(rolling, Fz * self.sigma0x * self.L * s_p * _one_minus_phi_over_a(a, math),
                      jnp.sign(slip) * g * Fz)
        return F + jnp.where(finite, self.sigma2x * v_r, 0.0) * Fz

    # -- along the patch --------------------------------------------------------------------------

    def critical_length(self, alpha, slip, Fz, vx, math=EXACT):
        """ζ_c, the length of the adhesion region from the leading edge, m (0 when sliding)."""
        st = self._state(alpha, slip, Fz, vx, math)
        return st.Ln * st.c

    def deformation(self, zeta, alpha, slip, Fz, vx, math=EXACT):
        """Steady-state bristle deformation (z_x, z_y) at ζ (m from the leading edge), m.

        Adhesion (ζ ≤ ζ_c): z_i = s_i ζ (1 − e^{−b_i})/b_i with b_i = ζ/Z_i (the LuGre steady
        state); sliding (ζ > ζ_c): z_i = (v_ri/‖v_r‖)(g/σ0i) κ(ζ) with
        κ = (F_n/F_n0)(4L/L_n)(ζ/L_n)(1 − ζ/L_n), zero at the trailing edge ζ = L_n (and beyond
        it). `zeta` broadcasts against the other inputs.
        """
        st = self._state(alpha, slip, Fz, vx, math)
        n = self._direction(st)
        zeta = jnp.asarray(zeta)
        stick = st.adhesion & (zeta <= st.Ln * st.c)
        has_patch = st.Ln > 0
        x = jnp.clip(zeta / jnp.where(has_patch, st.Ln, 1.0), 0.0, 1.0)
        kappa = jnp.where(has_patch, Fz / self.Fn0 * 4.0 * self.L
                          / jnp.where(has_patch, st.Ln, 1.0) * x * (1.0 - x), 0.0)
        out = []
        for w_i, n_i, sigma0 in ((st.w[0], n[0], self.sigma0x), (st.w[1], n[1], self.sigma0y)):
            b = sigma0 * st.w_norm * zeta / (st.g * st.rho_a)
            z_adh = w_i / st.rho_a * zeta * (1.0 - b * _chi(b, math))  # (1 − e^{−b})/b = 1 − bχ(b)
            out.append(jnp.where(stick, z_adh, n_i * st.g / sigma0 * kappa))
        return out[0], out[1]

    def stress(self, zeta, alpha, slip, Fz, vx, math=EXACT):
        """Tangential stress per unit length, k_b,i z_i(ζ) = σ0i f_ref z_i (N/m)."""
        zx, zy = self.deformation(zeta, alpha, slip, Fz, vx, math)
        f_ref = 1.5 * self.Fn0 / self.L
        return self.sigma0x * f_ref * zx, self.sigma0y * f_ref * zy

    def forces_quadrature(self, alpha, slip, Fz, vx, nodes=32, math=EXACT):
        """`forces` by numerical integration of `stress` along ζ (Gauss–Legendre, `nodes` points
        on each of [0, ζ_c] and [ζ_c, L_n]) plus the viscous term σ2 v_r F_n. Used to check the
        closed form; the inputs broadcast, ζ runs along a new last axis."""
        x, wts = np.polynomial.legendre.leggauss(nodes)
        x, wts = jnp.asarray(0.5 * (x + 1.0)), jnp.asarray(0.5 * wts)
        alpha, slip, Fz, vx = (jnp.expand_dims(jnp.asarray(v), -1) for v in (alpha, slip, Fz, vx))
        zc = self.critical_length(alpha, slip, Fz, vx, math)
        Ln = self.patch_length(Fz)
        total = [0.0, 0.0]
        for start, length in ((0.0, zc), (zc, Ln - zc)):
            qx, qy = self.stress(start + length * x, alpha, slip, Fz, vx, math)
            total = [total[0] + length * qx @ wts, total[1] + length * qy @ wts]
        st = self._state(alpha[..., 0], slip[..., 0], Fz[..., 0], vx[..., 0], math)
        visc = [self._viscous(st, st.w[i], s2, Fz[..., 0], vx[..., 0])
                for i, s2 in enumerate((self.sigma2x, self.sigma2y))]
        return total[0] + visc[0], total[1] + visc[1]

    # -- small-slip stiffnesses -------------------------------------------------------------------

    def _stiffness_factor(self, Fz):
        """(L_n/L)² = (F_n/F_n0)^{2q}: the load dependence of both small-slip stiffnesses."""
        if Fz is None:
            return 1.0
        return (self.patch_length(Fz) / self.L) ** 2

    def slip_stiffness(self, Fz=None):
        """C_s = dF_x/ds at s = 0, α = 0: (3/4) σ0x L F_n0 (F_n/F_n0)^{2q}, N per unit slip, at
        load `Fz` (N; default F_n0). Independent of F_n for q = 0, ∝ F_n for q = 1/2."""
        return 0.75 * self.sigma0x * self.L * self.Fn0 * self._stiffness_factor(Fz)

    def cornering_stiffness(self, Fz=None):
        """C_α = dF_y/dα at α = 0, s = 0: (3/4) σ0y L F_n0 (F_n/F_n0)^{2q}, N/rad, at load `Fz`
        (N; default F_n0). Independent of F_n for q = 0, ∝ F_n for q = 1/2."""
        return 0.75 * self.sigma0y * self.L * self.Fn0 * self._stiffness_factor(Fz)


_exact_forces = alpha_slope_forces(lambda tire, *args: tire._forces(*args),
                                   lambda tire, *args: tire.forces_and_alpha_slope(*args))
"""`HybridLuGre._forces` with `EXACT` functions and the closed-form α derivative as its JVP."""
