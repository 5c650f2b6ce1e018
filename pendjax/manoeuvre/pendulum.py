"""The pendulum turn of Yi et al. (2012) §IV–V: racing driver vs typical (MacAdam) driver.

The car is the paper's: `presets.ford_explorer_paper()` (calibrated to δ_c = 3.3°) as a two-track
model (`paper_twotrack`), and the labels use the same car's frozen (β_r, r) model. The racing
driver is a set of reconstructed open-loop inputs (`data/pendulum_inputs.csv`, with its provenance
in the header); the path it produces is the track. The typical driver is the MacAdam preview
driver on that track with a forward–backward velocity profile of aggressiveness a_x,max (the
bound on acceleration and braking alike), a lateral limit `TYPICAL_AY_MAX` and the vehicle braking
limit `BRAKING_LIMIT` as an outer bound, on the same car with a load-proportional brake split and
a wheel-slip limiter (`brakes.typical_brakes`; docs/paper.md §7).
For each run: travel time to the track's end, the agility metrics J̄, Ā of `pendjax.agility`
(Table III), and the stability label of every instant (Figs. 11–13), from the frozen (β_r, r)
model at that instant's condition (δ, v_x, s_f, s_r, ΔF = a_x h/(g l)); `unstable_stretches` and
`counterfactual_labels` say where a run leaves the stable region and why.
"""

from __future__ import annotations

import dataclasses
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from .._batch import bucket, pad_batch
from ..agility import Agility, agility
from ..conventions import EquilibriumKind, Label, load_shift_limits
from ..dynamics import RearSlipModel
from ..equilibrium import equilibria
from ..params import G, Condition, Vehicle
from ..presets import ford_explorer_paper, ford_explorer_vehicle
from ..region.engine import classify_states
from ..region.integrate import rk4_step
from ..tires import HybridLuGre
from .brakes import BrakeSystem, typical_brakes
from .driver import PreviewDriver, cornering_stiffness
from .profile import Track, velocity_profile
from .twotrack import Inputs, OpenLoop, Signals, TwoTrack, initial_state, simulate

DATA = pathlib.Path(__file__).resolve().parent / "data" / "pendulum_inputs.csv"
"""The racing driver's reconstructed inputs (CSV, '#' header with provenance)."""

BRAKING_LIMIT = 0.8 * G
"""The vehicle braking limit of the typical driver's velocity profile, m/s² (the paper's [28]
lists it apart from a_x,max): 0.8 g, docs/paper.md §7's first guess for the unknown value, below
the hybrid tire's braking peak (F_x/F_n ≈ 0.95 at F_n0, docs/paper.md §3.5). An outer bound only:
the profile brakes at min(a_x,max, BRAKING_LIMIT) (`typical_braking`)."""
TYPICAL_AY_MAX = 0.5 * G
"""The typical driver's lateral-acceleration limit a_y,max, m/s² (the paper's value is unknown):
0.5 g keeps the typical driver's |β_r| below 5° on the paper's car, as the paper reports (0.6 g
gives 9°, 0.7 g 12°)."""

REPORTED_LABELS = (Label.STABLE, Label.UNSTABLE_REGION_EXISTS, Label.NO_STABLE_REGION,
                   Label.UNDECIDED, Label.LIMIT_CYCLE)
"""The labels of a run's instants, in Table III's order: STABLE ○, UNSTABLE_REGION_EXISTS ★,
NO_STABLE_REGION △, UNDECIDED, then LIMIT_CYCLE ⬡ (the region labeller's; not the paper's)."""


# -- vehicle and tire ----------------------------------------------------------------------------


def explorer_vehicle() -> Vehicle:
    """The Ford Explorer substitute of docs/paper.md §4 Table II (`pendjax.presets`)."""
    return ford_explorer_vehicle()


def default_tire(vehicle: Vehicle | None = None):
    """The hybrid LuGre substitute tire with F_n0 = m g/4 of `vehicle` (default: the Explorer)."""
    vehicle = explorer_vehicle() if vehicle is None else vehicle
    return HybridLuGre(Fn0=float(vehicle.m) * G / 4)


def explorer_twotrack(tire=None) -> TwoTrack:
    """`TwoTrack` of the uncalibrated Explorer substitute, `tire` (default `default_tire()`) on
    every wheel."""
    vehicle = explorer_vehicle()
    tire = default_tire(vehicle) if tire is None else tire
    return TwoTrack(vehicle=vehicle, front=tire, rear=tire)


def paper_twotrack() -> TwoTrack:
    """`TwoTrack` of the paper's car, `presets.ford_explorer_paper()`: its vehicle, its front tire
    on the front wheels and its (calibrated) rear tire on the rear wheels. The default of
    `compare`."""
    model = ford_explorer_paper()
    return TwoTrack(vehicle=model.vehicle, front=model.front, rear=model.rear)


def rear_slip_model(model: TwoTrack) -> RearSlipModel:
    """The frozen (β_r, r) model of the same vehicle and tires (what the labels use)."""
    return RearSlipModel(model.vehicle, model.front, model.rear)


# -- the racing driver ---------------------------------------------------------------------------


def read_inputs(path=DATA) -> tuple[OpenLoop, float]:
    """The open-loop inputs of a CSV in the `pendulum_inputs.csv` format and its v0 (m/s)."""
    path = pathlib.Path(path)
    lines = path.read_text().splitlines()
    v0 = [float(ln.split("=")[1]) for ln in lines if ln.startswith("#") and "v0_mps" in ln]
    body = [ln for ln in lines if ln.strip() and not ln.startswith("#")]
    names = body[0].split(",")
    data = np.array([[float(v) for v in ln.split(",")] for ln in body[1:]])
    col = lambda name: jnp.asarray(data[:, names.index(name)], dtype=float)
    knots = Inputs(delta=col("delta_rad"), drive_f=col("drive_f_Nm"), drive_r=col("drive_r_Nm"),
                   brake_f=col("brake_f_Nm"), brake_r=col("brake_r_Nm"))
    if not v0:
        raise ValueError(f"{path} has no '# v0_mps = ...' header line")
    return OpenLoop(t=col("t_s"), knots=knots), v0[0]


def run_racing(model: TwoTrack, path=DATA, t_final: float = 12.0, dt: float = 5e-4,
               substeps: int = 20):
    """Simulate the racing driver's inputs from a straight free-rolling start: (t, Signals)."""
    inputs, v0 = read_inputs(path)
    return simulate(model, inputs, initial_state(model, v0), t_final, dt, substeps)


# -- the typical driver --------------------------------------------------------------------------


def ideal_brake_front(vehicle: Vehicle, a_brake: float) -> float:
    """Front share of the brake torque that brakes both axles at the same friction use at the
    deceleration `a_brake` (m/s²): the front axle's dynamic load share l_r/l + a h/(g l)."""
    return float(vehicle.lr / vehicle.l + a_brake * vehicle.h / (G * vehicle.l))


def typical_braking(ax_max: float, limit: float = BRAKING_LIMIT) -> float:
    """The typical driver's braking bound, m/s²: its aggressiveness a_x,max, the magnitude of
    its largest longitudinal acceleration either way (paper, Sec. V-A), within the vehicle
    limit `limit`."""
    return float(min(ax_max, limit))


def typical_driver(model: TwoTrack, track: Track, ax_max: float, *,
                   ay_max: float = TYPICAL_AY_MAX, a_brake: float | None = None,
                   brake_front: float | None = None, v_start: float = np.inf, v_max: float = 60.0,
                   preview: float = 1.0, lag: float = 0.1) -> PreviewDriver:
    """MacAdam preview driver following `track` at the forward–backward profile for `ax_max`.

    The profile's limits are `ax_max` (acceleration), `ay_max` (lateral) and `a_brake` (braking;
    default `typical_braking(ax_max)`, i.e. a_x,max within the vehicle's 0.8 g), m/s², and the
    speed caps `v_start` (first sample) and `v_max` (everywhere), m/s; see `velocity_profile`.
    `brake_front`: front share of the brake torque (default `ideal_brake_front(vehicle, a_brake)`).
    """
    a_brake = typical_braking(ax_max) if a_brake is None else a_brake
    v = model.vehicle
    W = v.m * G
    C_f = cornering_stiffness(model.front, W * v.lr / v.l)
    C_r = cornering_stiffness(model.rear, W * v.lf / v.l)
    v_ref = velocity_profile(track, ax_max, ay_max, a_brake, v_start, v_max=v_max)
    brake_front = ideal_brake_front(v, a_brake) if brake_front is None else brake_front
    return PreviewDriver(track=track, v_ref=v_ref, vehicle=v, C_f=C_f, C_r=C_r, preview=preview,
                         lag=lag, brake_front=brake_front)


def run_typical(model: TwoTrack, driver: PreviewDriver, t_final: float, dt: float = 5e-4,
                substeps: int = 20):
    """Simulate the preview driver from the track's start at its profile's initial speed."""
    tr = driver.track
    y0 = initial_state(model, float(driver.v_ref[0]), X=float(tr.X[0]), Y=float(tr.Y[0]),
                       psi=float(tr.psi[0]))
    return simulate(model, driver, y0, t_final, dt, substeps)


def finish_index(sig: Signals, track: Track) -> int | None:
    """First output sample past the line through the track's end normal to its heading."""
    c, s = np.cos(float(track.psi[-1])), np.sin(float(track.psi[-1]))
    dX, dY = np.asarray(sig.X) - float(track.X[-1]), np.asarray(sig.Y) - float(track.Y[-1])
    ahead = dX * c + dY * s
    past = np.nonzero(ahead >= 0)[0]
    return int(past[0]) if past.size else None


def truncate(t, sig: Signals, n: int):
    """The first n samples of (t, sig)."""
    return t[:n], jax.tree.map(lambda a: a[:n], sig)


# -- stability labels ----------------------------------------------------------------------------


def instant_conditions(sig: Signals, vehicle: Vehicle, every: int = 1):
    """States x = (β_r, r) (n, 2) and the frozen `Condition` (n,) of each (every-th) instant.

    An axle's slip ratio is its wheels' slips weighted by their normal loads, Σ F_z s / Σ F_z
    (the load each tire's force scales with; the plain mean where the axle carries no load,
    docs/paper.md §7); ΔF = a_x h/(g l) is clipped inside the range the (β_r, r) model accepts,
    v_x to ≥ 1 m/s.
    """
    pick = lambda a: jnp.asarray(a)[::every]
    Fz, slip = jnp.asarray(sig.Fz), jnp.asarray(sig.slip)

    def axle_slip(w):
        load = jnp.sum(Fz[:, w], axis=1)
        weighted = jnp.sum(Fz[:, w] * slip[:, w], axis=1) / jnp.where(load > 0, load, 1.0)
        return pick(jnp.where(load > 0, weighted, slip[:, w].mean(axis=1)))

    lo, hi = (float(b) for b in load_shift_limits(vehicle.lf, vehicle.lr))
    cond = Condition(
        delta=pick(sig.inputs.delta), vx=jnp.maximum(pick(sig.vx), 1.0),
        slip_f=jnp.clip(axle_slip(slice(0, 2)), -1.0, 1.0),
        slip_r=jnp.clip(axle_slip(slice(2, 4)), -1.0, 1.0),
        load_shift=jnp.clip(pick(sig.load_shift), 0.95 * lo, 0.95 * hi),
    )
    x = jnp.stack([pick(sig.beta_r), pick(sig.r)], axis=-1)
    return x, cond


def equilibrium_labeler(model: RearSlipModel, horizon: float = 15.0, dt: float = 0.01,
                        tol: float = 0.02, escape=(1.2, 3.0)):
    """An independent `labeler(x, cond)`: `pendjax.equilibria` and plain forward integration.

    A cross-check of the region engine's `classify_states` (no work queue, no certificate: a fixed
    horizon and a distance tolerance); cheaper to compile, so the tests use it.

    NO_STABLE_REGION if the condition has no valid stable equilibrium; otherwise the frozen
    (β_r, r) model `model.rhs` is integrated from x for `horizon` s (RK4, step `dt`, vmapped):
    STABLE if it ends within `tol` (max-norm, rad and rad/s) of a stable equilibrium,
    UNSTABLE_REGION_EXISTS if it left the escape box |β_r| ≤ escape[0] rad,
    |r| ≤ escape[1] rad/s, and UNDECIDED if neither (counted and reported, never merged).
    Batches are padded to a power of two, so runs of similar length share one compiled program.
    """
    n_steps = int(round(horizon / dt))

    @jax.jit
    def settle(x, cond):
        def one(x0, c):
            f = lambda z: model.rhs(z, c)

            def step(z, _):
                out = (jnp.abs(z[0]) > escape[0]) | (jnp.abs(z[1]) > escape[1])
                return jnp.where(out, z, rk4_step(f, z, dt)), None

            z, _ = jax.lax.scan(step, x0, None, length=n_steps)
            return z

        return jax.vmap(one)(x, cond)

    def labeler(x, cond):
        x = jnp.asarray(x)
        n = x.shape[0]
        x, cond = pad_batch((x, cond.broadcast(x.dtype)), bucket(n))
        eq = equilibria(model, cond)
        stable = eq.valid & (eq.kind == EquilibriumKind.STABLE)
        z = settle(x, cond)
        dist = jnp.max(jnp.abs(z[:, None, :] - jnp.nan_to_num(eq.points, nan=1e3)), axis=-1)
        converged = jnp.any(stable & (dist < tol), axis=-1)
        escaped = (jnp.abs(z[:, 0]) > escape[0]) | (jnp.abs(z[:, 1]) > escape[1])
        has = jnp.any(stable, axis=-1)
        lab = jnp.where(~has, int(Label.NO_STABLE_REGION), jnp.where(
            converged, int(Label.STABLE), jnp.where(escaped, int(Label.UNSTABLE_REGION_EXISTS),
                                                     int(Label.UNDECIDED))))
        return lab.astype(jnp.int8)[:n]

    return labeler


def region_labeler(model: RearSlipModel):
    """`pendjax.region.classify_states` bound to `model`: the default `labeler(x, cond)`."""
    return lambda x, cond: classify_states(model, x, cond)


# -- the comparison ------------------------------------------------------------------------------


@dataclasses.dataclass
class DriverRun:
    """One driver's run up to the track's end, its agility and stability labels.

    `labels` (int8 `Label` codes, one per `label_every`-th sample, at times `label_t`), with the
    states (n, 2) and frozen `Condition` (n,) they were computed from (`label_states`,
    `label_conditions`) and the output-sample index of each (`label_index`).
    """

    name: str
    t: np.ndarray
    signals: Signals
    agility: Agility
    label_t: np.ndarray
    labels: np.ndarray
    finished: bool
    label_states: np.ndarray | None = None
    label_conditions: Condition | None = None
    label_every: int = 1

    @property
    def label_index(self) -> np.ndarray:
        """Output-sample index of each labelled instant."""
        return np.arange(len(self.labels)) * self.label_every

    @property
    def label_s(self) -> np.ndarray:
        """Arclength travelled at each labelled instant, m."""
        return np.asarray(self.agility.s)[self.label_index]

    @property
    def travel_time(self) -> float:
        """Time to reach the track's end, s (the run's last time if it never did)."""
        return float(self.t[-1])

    @property
    def max_beta_r(self) -> float:
        """max |β_r| over the run, rad."""
        return float(np.max(np.abs(np.asarray(self.signals.beta_r))))

    def label_fractions(self, s_range=None) -> dict[str, float]:
        """Fraction of the labelled instants carrying each label (only those travelled within
        `s_range` = (s0, s1), m, if given)."""
        labels = self.labels
        if s_range is not None:
            s = self.label_s
            labels = labels[(s >= s_range[0]) & (s <= s_range[1])]
        n = max(len(labels), 1)
        return {k.name: float(np.sum(labels == k)) / n for k in REPORTED_LABELS}

    def unstable_stretches(self) -> list[dict]:
        """The runs of consecutive labelled instants outside the stable region (★, △ or ⬡, a limit
        cycle; UNDECIDED instants neither start nor end one), each a dict: `t` (start, end) s, `s` (start, end) m,
        `n` instants, `labels` (names present), `ax_min` (most negative a_x, m/s²),
        `load_shift_min`, `slip_f_min`, `slip_r_min` (most negative, over the stretch)."""
        bad = np.isin(self.labels, (Label.UNSTABLE_REGION_EXISTS, Label.NO_STABLE_REGION,
                                    Label.LIMIT_CYCLE))
        out, k = [], 0
        idx, s_lab = self.label_index, self.label_s
        ax = np.asarray(self.signals.ax)
        cond = self.label_conditions
        while k < len(bad):
            if not bad[k]:
                k += 1
                continue
            j = k
            while j + 1 < len(bad) and bad[j + 1]:
                j += 1
            sl = slice(k, j + 1)
            stretch = {"t": (float(self.label_t[k]), float(self.label_t[j])),
                       "s": (float(s_lab[k]), float(s_lab[j])), "n": j - k + 1,
                       "labels": sorted({Label(int(v)).name for v in self.labels[sl]}),
                       "ax_min": float(np.min(ax[idx[k]:idx[j] + 1]))}
            if cond is not None:
                for name in ("load_shift", "slip_f", "slip_r"):
                    stretch[f"{name}_min"] = float(np.min(np.asarray(getattr(cond, name))[sl]))
            out.append(stretch)
            k = j + 1
        return out

    def row(self) -> dict:
        """The Table III row: travel time (s), J̄ (m/s³), Ā, max |β_r| (deg), label fractions."""
        out = {"driver": self.name, "travel_time_s": self.travel_time,
               "J_bar_m_s3": float(self.agility.J_L), "A_bar": float(self.agility.A_L),
               "max_abs_beta_r_deg": float(np.rad2deg(self.max_beta_r)),
               "finished": self.finished}
        out.update({f"frac_{k}": v for k, v in self.label_fractions().items()})
        return out


def _finish(name, t, sig, track, labeler, vehicle, a_max, window, label_every, require_finish):
    n = finish_index(sig, track)
    finished = n is not None
    if not finished and require_finish:
        raise RuntimeError(f"{name} did not reach the end of the track in {float(t[-1]):.1f} s")
    if finished:
        t, sig = truncate(t, sig, n + 1)
    ag = agility(t, sig.vx, sig.vy, sig.r, sig.ax, sig.ay, a_max=a_max, window=window)
    x, cond = instant_conditions(sig, vehicle, label_every)
    labels = np.asarray(labeler(x, cond)) if labeler is not None else np.zeros(0, np.int8)
    return DriverRun(name, np.asarray(t), sig, ag, np.asarray(t)[::label_every], labels, finished,
                     label_states=np.asarray(x), label_conditions=cond, label_every=label_every)


def counterfactual_labels(run: DriverRun, labeler, **fields) -> np.ndarray:
    """The labels of `run`'s labelled instants with condition fields replaced by `fields` (e.g.
    `load_shift=0.0` or `slip_f=0.0, slip_r=0.0`): which input makes an instant unstable."""
    cond = run.label_conditions
    changed = {k: jnp.zeros_like(getattr(cond, k)) + v for k, v in fields.items()}
    new = dataclasses.replace(cond, **changed)
    return np.asarray(labeler(jnp.asarray(run.label_states), new))


def compare(model: TwoTrack | None = None, ax_maxes=(1.5, 3.0), *, labeler=None,
            path=DATA, t_racing: float = 12.0, t_typical: float = 40.0, dt: float = 5e-4,
            substeps: int = 20, window: int | None = 11, label_every: int = 10,
            ay_max: float = TYPICAL_AY_MAX, a_brake: float | None = None,
            brakes: BrakeSystem | None = None, v_max: float = 60.0,
            require_finish: bool = False) -> list[DriverRun]:
    """Run the racing driver, then the typical driver at each a_x,max, on the racing track.

    **Arguments:**
    - `model`: the `TwoTrack` (default `paper_twotrack()`, the paper's calibrated car).
    - `ax_maxes`: the typical driver's a_x,max values, m/s².
    - `labeler`: `labeler(x, cond) -> int8 labels` (default `region_labeler` of the
      `RearSlipModel` with the same vehicle and tires); `False` skips labelling.
    - `path`: the racing inputs CSV; `t_racing`: its duration, which defines the track, s;
      `t_typical`: the longest typical-driver run, s.
    - `dt`, `substeps`: RK4 step (s) and steps per output sample.
    - `window`: Savitzky–Golay window (samples) of the agility derivatives; `label_every`:
      label every n-th output sample.
    - `ay_max`, `a_brake`: the typical driver's lateral and braking limits, m/s²
      (`TYPICAL_AY_MAX`; `None`: `typical_braking(a_x,max)`; the paper's values are unknown).
    - `brakes`: the typical driver's `BrakeSystem` (default `typical_brakes()`: load split and
      slip limiter); the racing run keeps `model`'s own brakes.
    - `v_max`: the typical driver's speed cap, m/s (60: none on this track).
    - `require_finish`: raise if a typical driver does not reach the track's end.

    The typical driver starts where the racing driver did, at the racing driver's initial speed
    v0 (or less, if the profile must already brake there).

    **Returns:** a list of `DriverRun`: "racing", then "typical a_x,max=…" for each value. A_L uses
    a_max = max |a_y| of the racing run (the paper estimates it from the test data).
    """
    model = paper_twotrack() if model is None else model
    if labeler is None:
        labeler = region_labeler(rear_slip_model(model))
    labeler = None if labeler is False else labeler
    t, sig = run_racing(model, path, t_racing, dt, substeps)
    track = Track.from_xy(np.asarray(sig.X), np.asarray(sig.Y))
    a_max = float(np.max(np.abs(np.asarray(sig.ay))))
    common = dict(track=track, labeler=labeler, vehicle=model.vehicle, a_max=a_max, window=window,
                  label_every=label_every)
    runs = [_finish("racing", t, sig, require_finish=True, **common)]
    v0 = float(sig.vx[0])
    brakes = typical_brakes() if brakes is None else brakes
    typical_car = dataclasses.replace(model, brakes=brakes)
    for ax_max in ax_maxes:
        driver = typical_driver(typical_car, track, ax_max, ay_max=ay_max, a_brake=a_brake,
                                v_start=v0, v_max=v_max)
        tt, st = run_typical(typical_car, driver, t_typical, dt, substeps)
        runs.append(_finish(f"typical a_x,max={ax_max:g}", tt, st, require_finish=require_finish,
                            **common))
    return runs


def agility_correlations(run: DriverRun) -> dict[str, float]:
    """Pearson correlation of the lateral jerk with the relative lateral acceleration along `run`
    (Fig. 14c): `instantaneous` J(s) against A(s), and `running` the running averages J̄(s)
    against Ā(s) (the functional metrics (13), (17) up to s; the first 5 % of the samples, where
    the averages are dominated by the start, are left out)."""
    ag = run.agility
    J, A = np.asarray(ag.J), np.asarray(ag.A)
    Jb, Ab = np.asarray(ag.J_bar), np.asarray(ag.A_bar)
    start = len(Jb) // 20
    return {"instantaneous": float(np.corrcoef(J, A)[0, 1]),
            "running": float(np.corrcoef(Jb[start:], Ab[start:])[0, 1])}


def with_vx_dot(run: DriverRun) -> Condition:
    """`run`'s label conditions with the v̇_x term switched on: `vx_dot` = a_x + r v_y (m/s²) of
    each labelled instant, frozen there (`Condition.vx_dot`; the labels themselves drop it)."""
    sig, every = run.signals, run.label_every
    vx_dot = (jnp.asarray(sig.ax) + jnp.asarray(sig.r) * jnp.asarray(sig.vy))[::every]
    return dataclasses.replace(run.label_conditions, vx_dot=vx_dot)
