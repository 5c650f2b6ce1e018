"""Stable-handling envelopes (`pendjax.envelope`, `pendjax.beal_gerdes`, `pendjax.atlas.envelopes`,
`envelope_json`, `envelope_c`): the inscribed polygon holds no grid point labelled otherwise than
stable (random ellipses and blobs with UNDECIDED and LIMIT_CYCLE points, hypothesis) nor a
boundary crossing, has at most K rows of unit norm and lies in the window; for a disc it is
close to the regular K-gon, the optimum, whose area is (K/2π) sin(2π/K) of the disc's; the
Beal–Gerdes bounds equal μ g / v_x and the Magic Formula's and Fiala's peak slip angles
computed by hand; the JSON document round-trips and the CLI writes it; the compiled C export
answers as `Envelope.contains` and finds the nearest node as Python does."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import c_export as ce
import pendjax as pj
from helpers import check_rectangle, model_a, write_synthetic
from pendjax.atlas import envelope_c, envelope_json, envelopes
from pendjax.atlas.store import open_atlas
from pendjax.beal_gerdes import handling_envelope, limits
from pendjax.cli import main
from pendjax.conventions import Outcome
from pendjax.envelope import Envelope, inscribed, polygon_area

G = 9.81


def ellipse_grid(n_b, n_r, centre, axes, angle):
    """(labels, grid axes, stable mask) of a rotated ellipse of slot-0 labels, DIVERGED outside."""
    beta_r, r = np.linspace(-0.5, 0.5, n_b), np.linspace(-1.5, 1.5, n_r)
    B, R = np.meshgrid(beta_r, r, indexing="ij")
    # the ellipse in window units (β_r span 1, r span 3), rotated there
    u, v = (B - centre[0]), (R - centre[1]) / 3.0
    c, s = math.cos(angle), math.sin(angle)
    inside = ((c * u + s * v) / axes[0]) ** 2 + ((-s * u + c * v) / axes[1]) ** 2 <= 1
    return np.where(inside, 0, Outcome.DIVERGED).astype(np.int8), (beta_r, r), inside


def check_polygon(env: Envelope, labels, axes, k, intervals=None):
    """The guarantees: no non-stable point or crossing inside, ≤ k unit rows, in the window,
    at least one stable grid point inside."""
    beta_r, r = axes
    assert env.violations(labels, axes, intervals) == 0
    assert 3 <= len(env.b) <= k
    assert np.allclose(np.hypot(env.A[:, 0], env.A[:, 1]), 1.0, rtol=1e-14)
    v = env.vertices
    assert np.all((v[:, 0] >= beta_r[0] - 1e-12) & (v[:, 0] <= beta_r[-1] + 1e-12))
    assert np.all((v[:, 1] >= r[0] - 1e-12) & (v[:, 1] <= r[-1] + 1e-12))
    B, R = np.meshgrid(beta_r, r, indexing="ij")
    assert env.contains(B, R).any()
    # the vertices satisfy every row (to rounding): they are the polygon's
    assert np.all(v @ env.A.T <= env.b + 1e-12)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# found by CI: the regrowth about the vertices' mean, then the fit into the window, lost the
# only stable grid points (two, diagonal, around two holes) and kept a sliver between the rows
@example(n_b=18, n_r=12, k=9, cx=0.0, cy=0.0, a=0.125, e=0.5, angle=0.0, holes=2, seed=1)
@given(n_b=st.integers(12, 40), n_r=st.integers(12, 40), k=st.integers(3, 10),
       cx=st.floats(-0.2, 0.2), cy=st.floats(-0.6, 0.6), a=st.floats(0.12, 0.45),
       e=st.floats(0.15, 1.0), angle=st.floats(0, math.pi), holes=st.integers(0, 6),
       seed=st.integers(0, 2**16))
def test_the_inscribed_polygon_holds_no_point_labelled_otherwise(n_b, n_r, k, cx, cy, a, e, angle,
                                                                 holes, seed):
    labels, axes, inside = ellipse_grid(n_b, n_r, (cx, cy), (a, a * e), angle)
    if not inside.any():
        return
    rng = np.random.default_rng(seed)
    cells = np.argwhere(inside)
    for i, j in cells[rng.choice(len(cells), min(holes, len(cells) - 1), replace=False)]:
        labels[i, j] = rng.choice([Outcome.UNDECIDED, Outcome.LIMIT_CYCLE, Outcome.DIVERGED])
    env = inscribed(labels, axes, k=k)
    check_polygon(env, labels, axes, k)


@pytest.mark.parametrize("k", [4, 6, 8])
def test_a_disc_gets_close_to_the_regular_k_gon(k):
    """In window units the disc is a disc; with the exact column crossings as intervals, the
    polygon may pass the disc only between columns (within a step), so its area lies between
    the regular K-gon's (the optimum, less a little) and that of the disc grown by a step."""
    n = 96
    labels, axes, inside = ellipse_grid(n, n, (0.0, 0.0), (0.3, 0.3), 0.0)
    beta_r, r = axes
    half = 3.0 * 0.3 * np.sqrt(np.clip(1 - (beta_r / 0.3) ** 2, 0, None))
    iv = np.full((n, 1, 2), np.nan)
    has = inside.any(axis=1)
    iv[has, 0, 0], iv[has, 0, 1] = -half[has], half[has]
    env = inscribed(labels, axes, iv, k=k, stable_area=math.pi * 0.3 * 0.9)
    check_polygon(env, labels, axes, k, iv)
    ideal = k / (2 * math.pi) * math.sin(2 * math.pi / k)
    step = 1 / (n - 1)
    assert ideal - 0.01 <= env.fraction <= ideal * (1 + step / 0.3) ** 2


def test_an_empty_stable_set_gives_an_empty_envelope():
    labels = np.full((8, 8), Outcome.DIVERGED, np.int8)
    env = inscribed(labels, (np.linspace(-0.5, 0.5, 8), np.linspace(-1.5, 1.5, 8)), k=5)
    assert env.empty and env.fraction == 0.0 and not env.contains(0.0, 0.0)
    with pytest.raises(ValueError, match="at least 3"):
        inscribed(labels, (np.linspace(-0.5, 0.5, 8), np.linspace(-1.5, 1.5, 8)), k=2)


def test_envelope_json_round_trips():
    labels, axes, _ = ellipse_grid(20, 24, (0.05, 0.1), (0.3, 0.2), 0.4)
    env = inscribed(labels, axes, k=6, stable_area=0.5)
    back = Envelope.from_json(json.loads(json.dumps(env.to_json(), allow_nan=False)))
    assert np.array_equal(back.A, env.A) and np.array_equal(back.b, env.b)
    assert back.area == env.area and back.fraction == env.fraction


def test_beal_gerdes_bounds_are_the_hand_computed_ones():
    """Magic Formula (B, C, E, μ = 1): r_max = μ g / v_x; the peak slip angle solves
    C atan(x − E (x − atan x)) = π/2 at x = B α (independent of the load); with a load shift the
    axles' peaks still sum to μ m g."""
    model = model_a()
    t = model.rear
    x = brentq(lambda x: x - t.E * (x - math.atan(x)) - math.tan(math.pi / (2 * t.C)), 1e-3, 100)
    for vx, shift in ((10.0, 0.0), (25.0, 0.1), (40.0, -0.2)):
        lim = limits(model, pj.Condition(vx=vx, load_shift=shift))
        assert lim.r_max == pytest.approx(t.mu * G / vx, rel=1e-12)
        assert lim.alpha_pos == pytest.approx(x / t.B, abs=2e-6)
        assert lim.alpha_neg == pytest.approx(x / t.B, abs=2e-6) and not lim.pure_slip
    env = handling_envelope(model, pj.Condition(vx=20.0))
    assert np.array_equal(env.A, [[0, 1], [0, -1], [1, 0], [-1, 0]])
    assert env.area == pytest.approx(4 * (x / t.B) * (G / 20.0), rel=1e-5)
    assert env.contains(0.0, 0.0) and not env.contains(0.0, 1.01 * G / 20.0)


def test_beal_gerdes_peak_of_a_fiala_tire_is_its_full_sliding_angle():
    """Fiala: the force reaches μ F_z at tan α = 3 μ F_z / C, C = C_α F_z / F_z0 (its shortfall
    there falls as (1 − λ)³, so to 1e-12 the plateau starts within ~1e-4 of it, relative)."""
    fiala = pj.tires.Fiala(C_alpha=20.0, mu=0.9)
    model = pj.RearSlipModel(vehicle=model_a().vehicle, front=fiala, rear=fiala)
    lim = limits(model, pj.Condition(vx=20.0))
    assert lim.alpha_pos == pytest.approx(math.atan(3 * 0.9 / 20.0), rel=2e-4)
    assert lim.alpha_pos <= math.atan(3 * 0.9 / 20.0)
    assert lim.mu == pytest.approx(0.9, rel=1e-9)


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("envelope") / "synthetic.h5")


def test_atlas_envelopes_hold_no_unstable_point_and_the_cli_writes_them(synthetic, tmp_path,
                                                                        capsys):
    out = tmp_path / "envelopes.json"
    assert main(["atlas", "envelope", str(synthetic), "--sweep", "vx", "--k", "5",
                 "--json", str(out)]) == 0
    assert "vx:" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["format"] == envelopes.JSON_FORMAT and list(data["sweeps"]) == ["vx"]
    read = envelopes.read_json(data)["vx"]
    with open_atlas(synthetic) as atlas:
        s = atlas["vx"]
        axes = (s.axis("beta_r"), s.axis("r"))
        labels = s.read("labels").reshape(-1, axes[0].size, axes[1].size)
        iv = np.stack([s.read("interval_lo"), s.read("interval_hi")], -1).reshape(
            labels.shape[0], axes[0].size, -1, 2)
        for i, (entry, (env, hand)) in enumerate(zip(data["sweeps"]["vx"], read)):
            assert entry["condition"] == envelopes.nodes(s)[i]
            assert env.violations(labels[i], axes, iv[i]) == 0 and len(env.b) <= 5
            assert env.empty == (not (labels[i] >= 0).any())
            assert hand.b[0] == pytest.approx(G / entry["condition"]["vx"], rel=1e-12)  # μ = 1
            stable = labels[i] >= 0
            B, R = np.meshgrid(*axes, indexing="ij")
            inside = hand.contains(B, R)
            if stable.any():
                assert entry["comparison"]["missed"] == pytest.approx(
                    np.sum(stable & ~inside) / stable.sum())
    with pytest.raises(SystemExit) as refused:
        main(["atlas", "envelope", str(synthetic), "--k", "2"])
    assert refused.value.code == 2 and "at least 3 half-planes" in capsys.readouterr().err
    assert main(["atlas", "envelope", str(synthetic), "--json", str(synthetic)]) == 2
    assert main(["atlas", "envelope", str(synthetic), "--sweep", "nope"]) == 2
    assert "no sweep 'nope'" in capsys.readouterr().err


def test_the_polygon_area_is_the_shoelace_one():
    assert polygon_area([[0, 0], [2, 0], [2, 1], [0, 1]]) == 2.0


@pytest.mark.skipif(ce.compiler() is None, reason="no C compiler")
def test_the_c_envelopes_answer_as_python(synthetic, tmp_path):
    exe = ce.build_envelopes(synthetic, tmp_path, 6, ["vx", "slip"])
    rng = np.random.default_rng(3)
    with open_atlas(synthetic) as atlas:
        for k, name in enumerate(["vx", "slip"]):
            table = envelope_c.sweep_table(atlas[name], 6)
            n = 2000
            node = rng.integers(-1, len(table.envelopes) + 1, n)
            x = np.stack([rng.uniform(-0.6, 0.6, n), rng.uniform(-1.8, 1.8, n)], -1)
            x[::97] = np.nan
            cond = np.stack([rng.uniform(-0.1, 0.1, n), rng.uniform(5, 45, n),
                             rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n),
                             rng.uniform(-0.15, 0.15, n)], -1)
            cond[::101, 1] = np.nan
            got = ce.envelope_answers(exe, np.column_stack([np.full(n, k), node, x, cond]))
            for i in range(n):
                ok = 0 <= node[i] < len(table.envelopes)
                env = table.envelopes[node[i]] if ok else None
                want = int(env.contains(*x[i])) if ok else -1
                assert got[i, 0] == want, (name, i)
                assert got[i, 2] == (len(env.b) if ok else -1)
                c = dict(zip(pj.conventions.CONDITION_NAMES, cond[i]))
                assert got[i, 1] == envelope_c.node_index(table, c)
    assert b"PJX_ENVELOPE_K 6" in (tmp_path / "pjx_atlas.h").read_bytes()


def test_envelope_json_of_an_atlas_matches_its_sweep_envelopes(synthetic):
    data = envelope_json.atlas_json(synthetic, ["slip"], 4)
    with open_atlas(synthetic) as atlas:
        direct = envelopes.sweep_envelopes(atlas["slip"], 4)
    for entry, env in zip(data["sweeps"]["slip"], direct):
        assert entry["envelope"]["A"] == env.A.tolist()


def test_the_explorer_draws_each_node_envelope(synthetic, tmp_path):
    pytest.importorskip("bokeh")
    from pendjax.atlas.lookup import Lookup
    from pendjax.explore import page
    from pendjax.explore.nodes import SweepNodes

    with open_atlas(synthetic) as atlas:
        shown = SweepNodes(atlas["vx"], Lookup.open(synthetic), envelope=5)
        plain = SweepNodes(atlas["vx"], Lookup.open(synthetic))
        direct = envelopes.sweep_envelopes(atlas["vx"], 5)
        for n, env in enumerate(direct):
            cols = shown.columns(n)
            assert plain.columns(n)["hull_x"] == []
            if env.empty:
                assert cols["hull_x"] == []
                continue
            outline = np.column_stack([cols["hull_x"], cols["hull_y"]])
            assert np.array_equal(outline[0], outline[-1])               # closed
            assert np.array_equal(outline[:-1], env.vertices)
    html = page.write_explorer(synthetic, tmp_path / "page.html", envelope=5).read_text()
    assert "stable-handling envelope" in html and "hull_x" in html


def test_the_explorer_draws_each_node_beal_gerdes_envelope_beside_it(synthetic):
    """The page's store (its data, as written into the document) holds each node's Beal–Gerdes
    rectangle, the one of `limits` at the node's condition for the atlas's model (μ = 1 there:
    r_max = g / v_x), only when envelopes are asked for; the map draws it dashed, with its legend."""
    pytest.importorskip("bokeh")
    from bokeh.models import ColumnDataSource, GlyphRenderer, LegendItem

    from pendjax.atlas.tire_files import stored_spec
    from pendjax.explore import page
    from pendjax.explore.figures import HANDLING_COLOUR

    with open_atlas(synthetic) as atlas:
        model = stored_spec(atlas, synthetic).model()
        conds = envelopes.nodes(atlas["vx"])
    doc = page.explorer_document(synthetic, sweep="vx", envelope=5)
    stores = [m for m in doc.models if isinstance(m, ColumnDataSource) and "bg_x" in m.data]
    (store,) = [m for m in stores if len(m.data["bg_x"]) == len(conds) and
                m.data["state"][0]["sweep"] == "vx"]
    for n, cond in enumerate(conds):
        lim = limits(model, pj.Condition(**cond))
        assert lim.r_max == pytest.approx(G / cond["vx"], rel=1e-12)
        assert store.data["state"][n]["condition"] == cond
        check_rectangle(store.data["bg_x"][n], store.data["bg_y"][n], lim)
    dashed = [r for r in doc.models if isinstance(r, GlyphRenderer) and
              getattr(r.glyph, "line_dash", None) == [6] and r.glyph.line_color == HANDLING_COLOUR]
    assert dashed
    legends = {item.label.value for item in doc.models if isinstance(item, LegendItem)}
    assert "Beal–Gerdes envelope" in legends
    plain = page.explorer_document(synthetic, sweep="vx")
    assert all(row == [] for m in plain.models if isinstance(m, ColumnDataSource)
               and "bg_x" in m.data for row in m.data["bg_x"])


def test_a_region_batch_gets_one_envelope_per_condition():
    """`Region.envelope` (`of_region`) of a batch: each condition's `inscribed` of its labels,
    intervals and area (a stand-in Region with the fields it reads)."""
    from types import SimpleNamespace

    from pendjax.envelope import of_region

    first, axes, _ = ellipse_grid(16, 20, (0.0, 0.0), (0.3, 0.2), 0.3)
    second, _, _ = ellipse_grid(16, 20, (0.1, -0.2), (0.2, 0.3), 1.0)
    labels = np.stack([first, second])
    intervals = np.full((2, 16, 1, 2), np.nan)
    grid = SimpleNamespace(axes=lambda: axes)
    region = SimpleNamespace(labels=labels, grid=grid,
                             summary=SimpleNamespace(intervals=intervals, area=np.array([0.4, 0.5])))
    out = of_region(region, 5)
    assert out.shape == (2,)
    for i in range(2):
        alone = inscribed(labels[i], axes, intervals[i], 5, [0.4, 0.5][i])
        assert np.array_equal(out[i].A, alone.A) and out[i].stable_area == [0.4, 0.5][i]
    with pytest.raises(ValueError, match="no grid labels"):
        of_region(SimpleNamespace(labels=None), 5)
