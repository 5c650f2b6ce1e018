"""Tire force curves of any set of tires: pure slip (the paper's Fig. 3) and combined slip (Remark 2).

Each function takes `tires`, a dict name → tire (anything with `forces(alpha, slip, Fn, vx) ->
(Fx, Fy)`, see `pendjax.tires.base`), draws one curve per tire and load (or held slip) and returns
the matplotlib Figure; nothing is written to disk. Line styles tell the tires apart, colours the
loads (or the held slip). Forces are in kN, or per unit load F/F_n [–] with `normalise=True`; slip
ratios s are dimensionless, slip angles α in degrees; the wheel speed `vx` is in m/s.
"""

from __future__ import annotations

import numpy as np

LINESTYLES = ("-", "--", ":", "-.")
"""Line style of the i-th tire (cycled)."""
SAMPLES = 401
"""Points per curve by default; one array shape for all curves, so JAX compiles the eager
operations of a tire's `forces` once."""


def _forces(tire, alpha, slip, Fn, vx):
    """(F_x, F_y) of `tire` as numpy arrays, N, at broadcast α (rad), s, F_n (N)."""
    import jax.numpy as jnp

    arrays = np.broadcast_arrays(*(np.asarray(v, float) for v in (alpha, slip, Fn)))
    Fx, Fy = tire.forces(*(jnp.asarray(x) for x in arrays), vx)
    return np.asarray(Fx), np.asarray(Fy)


def _scale(Fn, normalise):
    """Factor from N to the plotted force unit: 1/F_n, or 1/1000 (kN)."""
    return 1.0 / Fn if normalise else 1e-3


def _force_label(component, normalise):
    return f"F_{component}/F_n [–]" if normalise else f"F_{component} [kN]"


def _axes(ax, figsize=(6.0, 4.4)):
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=figsize)
    return ax


def _family(ax, tires, params, curve, param_labels, legend_locs=("upper left", "lower right")):
    """Draw `curve(tire, p) -> (x, y)` for every tire (line style) and parameter p (colour), with
    one legend for the tires and one for the parameters."""
    from matplotlib.lines import Line2D

    for i, tire in enumerate(tires.values()):
        for j, p in enumerate(params):
            x, y = curve(tire, p)
            ax.plot(x, y, LINESTYLES[i % len(LINESTYLES)], color=f"C{j}", lw=1.3)
    styles = [Line2D([], [], color="k", ls=LINESTYLES[i % len(LINESTYLES)], label=name)
              for i, name in enumerate(tires)]
    colours = [Line2D([], [], color=f"C{j}", label=label) for j, label in enumerate(param_labels)]
    ax.add_artist(ax.legend(handles=styles, loc=legend_locs[0], fontsize=7))
    ax.legend(handles=colours, loc=legend_locs[1], fontsize=7)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.axvline(0.0, color="k", lw=0.5)
    ax.grid(alpha=0.3)


def longitudinal_curves(tires: dict, loads, *, vx: float = 25.0, slips=None, normalise: bool = False,
                        ax=None):
    """F_x(s) at α = 0, one curve per tire and normal load F_n (N): the paper's Fig. 3.

    `slips`: the slip ratios (default `SAMPLES` points in [−1, 1]); `ax`: draw into these Axes (a
    new figure if None). **Returns:** the Figure.
    """
    ax = _axes(ax)
    s = np.linspace(-1.0, 1.0, SAMPLES) if slips is None else np.asarray(slips, float)
    loads = [float(Fn) for Fn in np.ravel(loads)]

    def curve(tire, Fn):
        Fx, _ = _forces(tire, 0.0, s, Fn, vx)
        return s, Fx * _scale(Fn, normalise)

    _family(ax, tires, loads, curve, [f"F_n = {Fn:.0f} N" for Fn in loads])
    ax.set(xlabel="s [–]", ylabel=_force_label("x", normalise), title=f"F_x(s), α = 0, v = {vx:g} m/s")
    return ax.figure


def lateral_curves(tires: dict, loads, *, vx: float = 25.0, alphas_deg=None, normalise: bool = False,
                   ax=None):
    """F_y(α) at s = 0, one curve per tire and normal load F_n (N).

    `alphas_deg`: the slip angles, deg (default `SAMPLES` points in [−20°, 20°]); `ax` as for
    `longitudinal_curves`. **Returns:** the Figure.
    """
    ax = _axes(ax)
    a = np.linspace(-20.0, 20.0, SAMPLES) if alphas_deg is None else np.asarray(alphas_deg, float)
    loads = [float(Fn) for Fn in np.ravel(loads)]

    def curve(tire, Fn):
        _, Fy = _forces(tire, np.radians(a), 0.0, Fn, vx)
        return a, Fy * _scale(Fn, normalise)

    _family(ax, tires, loads, curve, [f"F_n = {Fn:.0f} N" for Fn in loads])
    ax.set(xlabel="α [deg]", ylabel=_force_label("y", normalise), title=f"F_y(α), s = 0, v = {vx:g} m/s")
    return ax.figure


def pure_slip(tires: dict, loads, *, vx: float = 25.0, normalise: bool = False):
    """`longitudinal_curves` and `lateral_curves` side by side (the samples a tire fit matches).
    **Returns:** the Figure."""
    import matplotlib.pyplot as plt

    fig, (ax_x, ax_y) = plt.subplots(1, 2, figsize=(11.0, 4.4))
    longitudinal_curves(tires, loads, vx=vx, normalise=normalise, ax=ax_x)
    lateral_curves(tires, loads, vx=vx, normalise=normalise, ax=ax_y)
    fig.tight_layout()
    return fig


def combined_slip(tires: dict, Fn: float, *, vx: float = 25.0, slips=(0.0, 0.05, 0.1, 0.2),
                  alphas_deg=(0.0, 2.0, 5.0, 10.0), normalise: bool = True):
    """Combined slip at one normal load `Fn` (N), two panels: F_y(α) at each held slip ratio in
    `slips`, and F_x(s) at each held slip angle in `alphas_deg` (deg). **Returns:** the Figure."""
    import matplotlib.pyplot as plt

    fig, (ax_y, ax_x) = plt.subplots(1, 2, figsize=(11.0, 4.4))
    a = np.linspace(-20.0, 20.0, SAMPLES)
    s = np.linspace(-1.0, 1.0, SAMPLES)
    scale = _scale(Fn, normalise)

    def fy_at_slip(tire, slip):
        return a, _forces(tire, np.radians(a), slip, Fn, vx)[1] * scale

    def fx_at_angle(tire, alpha_deg):
        return s, _forces(tire, np.radians(alpha_deg), s, Fn, vx)[0] * scale

    _family(ax_y, tires, slips, fy_at_slip, [f"s = {x:g}" for x in slips])
    ax_y.set(xlabel="α [deg]", ylabel=_force_label("y", normalise),
             title=f"F_y(α) at held s, F_n = {Fn:.0f} N, v = {vx:g} m/s")
    _family(ax_x, tires, alphas_deg, fx_at_angle, [f"α = {x:g}°" for x in alphas_deg])
    ax_x.set(xlabel="s [–]", ylabel=_force_label("x", normalise),
             title=f"F_x(s) at held α, F_n = {Fn:.0f} N, v = {vx:g} m/s")
    fig.tight_layout()
    return fig


def friction_envelope(tires: dict, Fn: float, *, vx: float = 25.0, alphas_deg=(2.0, 5.0, 10.0, 20.0),
                      normalise: bool = True, ax=None):
    """F_y against F_x at each held slip angle in `alphas_deg` (deg) as s sweeps [−1, 1] (braking
    to traction), at one normal load `Fn` (N): the combined-slip envelope ("friction circle").
    **Returns:** the Figure."""
    ax = _axes(ax, figsize=(6.0, 4.8))
    s = np.linspace(-1.0, 1.0, SAMPLES)
    scale = _scale(Fn, normalise)

    def curve(tire, alpha_deg):
        Fx, Fy = _forces(tire, np.radians(alpha_deg), s, Fn, vx)
        return Fx * scale, Fy * scale

    _family(ax, tires, alphas_deg, curve, [f"α = {x:g}°" for x in alphas_deg],
            legend_locs=("upper left", "upper right"))
    ax.set(xlabel=_force_label("x", normalise), ylabel=_force_label("y", normalise),
           title=f"F_x–F_y at held α, s ∈ [−1, 1], F_n = {Fn:.0f} N, v = {vx:g} m/s")
    ax.set_aspect("equal", adjustable="datalim")
    return ax.figure
