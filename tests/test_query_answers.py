"""Answers that say where they were computed (the sweep, the condition, what was clipped or taken
at the nominal value) on every path (scalar, numpy, JAX, CLI text, JSON, CSV); the sweep choice
that prefers a sweep holding the query to clipping it onto another; refusals that name every
sweep; CSV logs with extra columns; the out-of-range check under `jit` on every output; the JAX
and numpy classifiers agreeing bit for bit on region edges, with and without x64; readable
reprs of `Atlas` and `Lookup`.

The atlases are written directly (tests/helpers.py's `write_atlas`: no region program is
compiled), with surfaces linear in every axis where an expected value is needed."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pendjax.atlas.lookup import Lookup, OutOfRange
from pendjax.atlas.query import Atlas
from pendjax.cli import main
from pendjax.conventions import CONDITION_NAMES, Outcome
from helpers import RANDOM_SPEC, SPEC, surfaces, write_atlas, write_synthetic


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """tests/helpers.py's synthetic atlas: sweeps "vx", "slip" (slip_r tied to slip_f) and
    the 5-D "full" (δ ±0.04, v_x 15–35, slips ±0.1, ΔF ±0.1); the nominal point is the
    conventions' (δ = 0, v_x = 25, no slip, ΔF = 0)."""
    return write_synthetic(tmp_path_factory.mktemp("answers") / "synthetic.h5")


@pytest.fixture(scope="module")
def atlas(synthetic):
    return Atlas.open(synthetic)


def expected_margin(beta_r, r, **cond):
    """The margin of the synthetic surfaces at a condition (omitted axes at the nominal point)."""
    at = {"delta": 0.0, "vx": 25.0, "slip_f": 0.0, "slip_r": 0.0, "load_shift": 0.0, **cond}
    lo, hi = surfaces(beta_r, *(at[k] for k in CONDITION_NAMES))
    return min(r - lo, hi - r)


# -- where an answer was computed ------------------------------------------------------------------


INSIDE_FULL = dict(vx=22.0, delta=0.02, load_shift=-0.05)
"""The issue's query: inside the 5-D sweep "full" (slips omitted: nominal 0, inside ±0.1), not in
the one-axis sweeps (which hold δ = 0, ΔF = 0, v_x = 25)."""


def paths(synthetic, atlas):
    """The classifier paths, each a function of (beta_r, r, **conditions)."""
    lookup = Lookup.open(synthetic)
    return {"scalar": lookup.classify,
            "numpy": lambda b, r, **c: lookup.classify(np.array([b]), np.array([r]), **c),
            "jax": lambda b, r, **c: atlas.classify(jnp.array([b]), jnp.array([r]), **c)}


@pytest.mark.parametrize("mode", ["error", "clip"])
def test_a_query_inside_a_sweep_that_varies_it_is_answered_there(synthetic, atlas, mode):
    """Before: refused (error) or answered from "vx" at δ = 0, ΔF = 0, v_x = 22 (clip), the
    answer saying neither."""
    for name, classify in paths(synthetic, atlas).items():
        answer = classify(0.1, 0.2, **INSIDE_FULL, out_of_range=mode)
        assert answer.sweep == "full", name
        assert answer.nominal == ("slip_f", "slip_r") and answer.clipped == (), name
        assert {k: float(np.ravel(v)[0]) for k, v in answer.condition.items()} == {
            "delta": 0.02, "vx": 22.0, "slip_f": 0.0, "slip_r": 0.0, "load_shift": -0.05}, name
        assert float(np.ravel(answer.margin)[0]) == pytest.approx(
            expected_margin(0.1, 0.2, **INSIDE_FULL), abs=1e-12), name


def test_a_clipped_answer_says_what_it_clipped(synthetic, atlas):
    for name, classify in paths(synthetic, atlas).items():
        answer = classify(0.6, 0.2, vx=45.0, group="vx", out_of_range="clip")
        assert answer.sweep == "vx" and answer.clipped == ("beta_r", "vx"), name
        assert float(np.ravel(answer.condition["vx"])[0]) == 40.0, name
        assert answer.nominal == (), name
    one = Lookup.open(synthetic).classify(0.6, 0.2, vx=45.0, group="vx", out_of_range="clip")
    assert one.where() == ("sweep 'vx' at delta 0 rad, vx 40 m/s, slip_f 0, slip_r 0, "
                           "load_shift 0; clipped onto it: beta_r 0.6 → 0.5 rad, vx 45 → 40 m/s")
    # per query: only the second is moved, and an INVALID query has no condition
    batch = Lookup.open(synthetic, group="vx").classify(
        np.array([0.1, 0.1, np.nan]), 0.2, vx=np.array([22.0, 45.0, 22.0]), out_of_range="clip")
    assert batch.moved["vx"].tolist() == [False, True, False] and batch.clipped == ("vx",)
    assert batch.condition["vx"][:2].tolist() == [22.0, 40.0] and np.isnan(batch.condition["vx"][2])


def test_a_query_outside_every_sweep_is_clipped_onto_the_one_that_moves_least(synthetic, atlas):
    """v_x = 45 lies outside every sweep; "vx" would also move δ = 0.01 onto its 0, "full" moves
    v_x alone (onto 35)."""
    for name, classify in paths(synthetic, atlas).items():
        answer = classify(0.1, 0.2, vx=45.0, delta=0.01, out_of_range="clip")
        assert answer.sweep == "full" and answer.clipped == ("vx",), name
        assert float(np.ravel(answer.condition["delta"])[0]) == 0.01, name
        assert float(np.ravel(answer.margin)[0]) == pytest.approx(
            expected_margin(0.1, 0.2, vx=35.0, delta=0.01), abs=1e-12), name


def test_a_fixed_axis_replaced_by_the_sweeps_value_counts_as_clipped(synthetic):
    answer = Lookup.open(synthetic, group="vx").classify(0.1, 0.2, vx=22.0, delta=0.02,
                                                         out_of_range="clip")
    assert answer.clipped == ("delta",) and answer.condition["delta"] == 0.0
    assert answer.margin == pytest.approx(expected_margin(0.1, 0.2, vx=22.0), abs=1e-12)


def test_a_refusal_names_every_sweep_and_why(synthetic):
    """Before: `delta = 0.2 must equal 0 in sweep 'vx'` (the first sweep only)."""
    lookup = Lookup.open(synthetic)
    for b in (0.1, np.array([0.1, 0.0])):
        with pytest.raises(OutOfRange) as err:
            lookup.classify(b, 0.2, vx=22.0, delta=0.2)
        text = str(err.value)
        assert "no sweep of this atlas holds this query" in text
        assert "delta = 0.2 must equal 0 in sweep 'vx'" in text
        assert "delta = 0.2 must equal 0 in sweep 'slip'" in text
        assert "delta = 0.2 is outside [-0.04, 0.04] of sweep 'full'" in text
        assert "(slip_f, slip_r, load_shift omitted: at the nominal value)" in text


def test_an_omitted_axis_takes_the_nominal_value_of_the_atlas_spec(tmp_path):
    """The spec's `[nominal]` table, not the paper's point: v_x = 20 here."""
    path = write_synthetic(tmp_path / "nominal.h5", SPEC + "[nominal]\nvx = 20.0\n")
    for b in (0.1, np.array([0.1])):
        answer = Lookup.open(path).classify(b, 0.2)
        assert answer.sweep == "vx" and answer.nominal == ("vx",)
        assert float(np.ravel(answer.condition["vx"])[0]) == 20.0
        assert float(np.ravel(answer.margin)[0]) == pytest.approx(
            expected_margin(0.1, 0.2, vx=20.0), abs=1e-12)


def test_a_named_sweep_still_needs_the_axes_it_varies(synthetic):
    with pytest.raises(ValueError, match="delta is required: it varies in sweep 'full'"):
        Lookup.open(synthetic).classify(0.1, 0.2, vx=22.0, group="full")


def test_answers_traced_by_jax_carry_no_stale_context(atlas):
    out = jax.jit(lambda b: atlas.classify(b, 0.2, vx=22.0, group="vx"))(jnp.array([0.1]))
    assert out.sweep is None and out.condition is None and out.clipped == ()


# -- the CLI ---------------------------------------------------------------------------------------


def test_cli_text_and_json_say_where_the_answer_was_computed(synthetic, capsys):
    argv = ["atlas", "query", str(synthetic), "--beta-r", "0.1", "--r", "0.2", "--vx", "22",
            "--delta", "0.02", "--load-shift", "-0.05"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert ("(sweep 'full' at delta 0.02 rad, vx 22 m/s, slip_f 0 (nominal), slip_r 0 (nominal), "
            "load_shift -0.05)") in text
    assert main(argv + ["--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["sweep"] == "full" and got["clipped"] == [] and got["nominal"] == ["slip_f", "slip_r"]
    assert got["condition"] == {"delta": 0.02, "vx": 22.0, "slip_f": 0.0, "slip_r": 0.0,
                                "load_shift": -0.05}
    assert got["query"] == {"beta_r": 0.1, "r": 0.2, "vx": 22.0, "delta": 0.02, "load_shift": -0.05}
    clip = ["atlas", "query", str(synthetic), "--beta-r", "0.1", "--r", "0.2", "--vx", "45",
            "--group", "vx", "--out-of-range", "clip"]
    assert main(clip) == 0
    assert "clipped onto it: vx 45 → 40 m/s" in capsys.readouterr().out
    assert main(clip + ["--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["clipped"] == ["vx"] and got["condition"]["vx"] == 40.0 and got["query"]["vx"] == 45.0


def test_cli_refusal_names_every_sweep(synthetic, capsys):
    assert main(["atlas", "query", str(synthetic), "--beta-r", "0.1", "--r", "0.2", "--vx", "22",
                 "--delta", "0.2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(f"sweep '{s}'" in err for s in ("vx", "slip", "full"))


def test_cli_csv_keeps_other_columns_writes_lf_and_says_where(synthetic, tmp_path, capsys):
    """Before: `unknown column 'time'`, and CRLF line endings."""
    samples, result = tmp_path / "log.csv", tmp_path / "labels.csv"
    samples.write_bytes(b"time,beta_r,r,vx,note\r\n0.00,0.1,0.2,22,a\r\n0.01,0.1,0.2,45,\"b,c\"\r\n"
                        b"0.02,,0.1,20,\r\n")
    assert main(["atlas", "query", str(synthetic), "--csv", str(samples), "--out", str(result),
                 "--group", "vx", "--out-of-range", "clip"]) == 0
    assert "time, note are not query arguments" in capsys.readouterr().err
    data = result.read_bytes()
    assert b"\r" not in data
    lines = data.decode().split("\n")
    assert lines[0] == ("time,beta_r,r,vx,note,label,margin,error,confident,sweep,condition_delta,condition_vx,"
                        "condition_slip_f,condition_slip_r,condition_load_shift,clipped,nominal")
    rows = [line.split(",") for line in lines[1:] if line]
    assert [r[0] for r in rows] == ["0.00", "0.01", "0.02"] and lines[2].endswith(",vx,")
    assert '"b,c"' in lines[2]
    margin = expected_margin(0.1, 0.2, vx=22.0)
    assert rows[0][5] == "STABLE" and float(rows[0][6]) == pytest.approx(margin, abs=1e-12)
    assert rows[0][9] == "vx" and float(rows[0][11]) == 22.0
    assert rows[-1][5] == "INVALID" and rows[-1][11] == "nan"
    assert main(["atlas", "query", str(synthetic), "--csv", str(samples), "--json",
                 "--group", "vx", "--out-of-range", "clip"]) == 0
    objects = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert list(objects[1])[:5] == ["time", "beta_r", "r", "vx", "note"]
    assert objects[1]["time"] == "0.01" and objects[1]["note"] == "b,c"
    assert objects[1]["clipped"] == ["vx"] and objects[1]["condition"]["vx"] == 40.0


@pytest.mark.parametrize("text, message", [
    ("beta_r,r,vx\n0.1,0.2\n", "line 2: 2 field(s), the header has 3 (beta_r, r, vx): column vx "
                               "has no value"),
    ("beta_r,r\n0.1,0.2,9\n", "line 2: 3 field(s), the header has 2 (beta_r, r): field 3 has no "
                              "column"),
    ("time,beta_r,r\nnoon,0.1,x\n", "line 2, column r: 'x' is not a number"),
    ("beta_r,r,label\n0.1,0.2,a\n", "line 1: column 'label' is a name the output adds"),
])
def test_cli_csv_names_a_bad_row_by_line_and_column(synthetic, tmp_path, capsys, text, message):
    samples = tmp_path / "bad.csv"
    samples.write_text(text)
    assert main(["atlas", "query", str(synthetic), "--csv", str(samples)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


# -- the out-of-range check under jit --------------------------------------------------------------


def test_out_of_range_under_jit_fails_whichever_output_is_used(atlas, synthetic):
    """Before: the check rode on the margin only; a jitted function using only the label
    returned a confident label for v_x = 45 (outside 10–40)."""
    outputs = {"label": lambda b, vx: atlas.classify(b, 0.1, vx=vx, group="vx").label,
               "margin": lambda b, vx: atlas.classify(b, 0.1, vx=vx, group="vx").margin,
               "undecided": lambda b, vx: atlas.assess(b, 0.1, vx=vx, group="vx").undecided}
    b = jnp.linspace(-0.4, 0.2, 4)
    expected = Lookup.open(synthetic).assess(np.asarray(b), 0.1, vx=22.0, group="vx")
    for name, fn in outputs.items():
        jitted = jax.jit(fn)
        np.testing.assert_array_equal(np.asarray(jitted(b, 22.0)), getattr(expected, name))
        with pytest.raises(Exception, match="outside the axes of sweep 'vx'"):
            jax.block_until_ready(jitted(b, 45.0))


# -- JAX and numpy on region edges -----------------------------------------------------------------


def edge_columns(c, beta_r, r):
    """One stable interval per column whose bounds lie where a built atlas puts them (the r
    window's ends, or half-way between r nodes), random per condition: many edges shared by
    neighbouring columns, so that states exactly on an edge are tested between nodes too."""
    seed = int(1e6 * abs(np.sum([c[k] for k in CONDITION_NAMES], axis=0).sum())) % 2 ** 32
    rng = np.random.default_rng(seed)
    n, nb = c["vx"].size, beta_r.size
    bounds = np.concatenate([[r[0]], 0.5 * (r[1:] + r[:-1]), [r[-1]]])
    e = np.sort(rng.choice(bounds.size, (n, nb, 2)), axis=-1)
    lo = np.where(rng.random((n, nb, 1)) < 0.3, r[0], bounds[e[..., :1]])
    hi = np.where(rng.random((n, nb, 1)) < 0.3, r[-1], bounds[e[..., 1:]])
    labels = np.where((r >= lo) & (r <= hi), 0, Outcome.DIVERGED).astype(np.int8)
    return {"interval_lo": lo, "interval_hi": hi, "exists": np.ones(n, np.int8), "labels": labels}


@pytest.fixture(scope="module")
def edges(tmp_path_factory):
    return write_atlas(tmp_path_factory.mktemp("edges") / "edges.h5", RANDOM_SPEC, edge_columns)


def edge_queries(meta, rng):
    """A dense β_r line (301 values) times every r on an edge (nodes, half-way points, window
    ends), at a random condition of the sweep."""
    r = np.linspace(*meta.r_window, meta.n_r)
    rq = np.concatenate([r, 0.5 * (r[1:] + r[:-1])])
    b, rr = np.meshgrid(np.linspace(meta.beta_r[0], meta.beta_r[-1], 301), rq, indexing="ij")
    return b, rr, {d: float(rng.uniform(a[0], a[-1])) for d, a in zip(meta.varying, meta.axes)}


@pytest.mark.parametrize("x64", [True, False])
def test_jax_and_numpy_agree_bit_for_bit_on_region_edges(edges, x64):
    """Before: XLA fused multiply-adds gave margins 1 ulp off numpy's (with x64), and without x64
    the JAX path ran in float32: labels of states on an edge differed (4–6 of 37 625 here)."""
    lookup, rng, on_edge = Lookup.open(edges), np.random.default_rng(3), 0
    with jax.enable_x64(x64):
        atlas = Atlas.open(edges)
        for name, meta in lookup.metas.items():
            for _ in range(3):
                b, r, cond = edge_queries(meta, rng)
                want = lookup.classify(b, r, group=name, **cond)
                got = atlas.classify(b, r, group=name, **cond)
                np.testing.assert_array_equal(np.asarray(got.label), want.label)
                margin = want.margin if x64 else want.margin.astype(np.float32)
                np.testing.assert_array_equal(np.asarray(got.margin), margin)
                on_edge += np.count_nonzero(want.margin == 0.0)
    assert on_edge > 100  # states exactly on an edge were asked


# -- reprs -----------------------------------------------------------------------------------------


def test_atlas_and_lookup_reprs_name_the_file_sweeps_and_sizes(synthetic, atlas):
    for obj, kind in ((Lookup.open(synthetic), "Lookup"), (atlas, "Atlas")):
        text = repr(obj)
        assert text.startswith(f"{kind} of '{synthetic}': 3 sweep(s) on a 9 × 13 (β_r × r) grid")
        assert "object at" not in text
        assert "  vx    4 condition(s): vx 4 values 10…40 m/s" in text
        assert "  slip  2 condition(s): slip_f 2 values 0…0.1, slip_r = slip_f (tied)" in text
        assert "  full  108 condition(s): delta 3 values -0.04…0.04 rad" in text
    assert repr(Lookup.open(synthetic, group="vx")).startswith(
        f"Lookup of '{synthetic}': 1 sweep(s) on a 9 × 13 (β_r × r) grid, default sweep 'vx'")
