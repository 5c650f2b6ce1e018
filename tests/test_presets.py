"""Presets against the numbers reported independently in docs/paper.md §4, and the preset table of
the atlas spec (every name a spec accepts builds a model; the default atlas uses the paper's car)."""

import inspect
import json
import pathlib

import numpy as np
import pytest

import pendjax as pj
from pendjax.atlas.spec import PRESETS, load_spec, parse_spec

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_explorer_hybrid_at_zero_steering_matches_the_reconstruction_check():
    # docs/paper.md §4: "one stable node (a focus, eigenvalues −5.95 ± 2.99i) and two symmetric
    # saddles at (β_r, r) ≈ (∓13.7°, ±0.353 rad/s)" for the substitutes at 25 m/s
    model = pj.presets.ford_explorer("hybrid")
    eq = pj.equilibria(model, pj.Condition(vx=25.0))
    valid = np.asarray(eq.valid)
    pts, kinds = np.asarray(eq.points)[valid], np.asarray(eq.kind)[valid]
    assert list(kinds) == [pj.SADDLE, pj.STABLE, pj.SADDLE]
    np.testing.assert_allclose(np.degrees(pts[[0, 2], 0]), [-13.7, 13.7], atol=0.05)
    np.testing.assert_allclose(pts[[0, 2], 1], [0.353, -0.353], atol=0.001)
    eig = np.asarray(eq.eigvals)[valid][1]
    np.testing.assert_allclose(sorted(eig, key=lambda z: z.imag), [-5.95 - 2.99j, -5.95 + 2.99j], atol=0.01)


def test_front_heavy_explorer_has_no_fold_at_nominal_load():
    # docs/paper.md §4: with l_f = 1.30, l_r = 1.55 the front axle saturates first and the
    # stable node survives, so δ_c is NaN and the event is NO_FOLD, not another bifurcation
    info = pj.critical_steering_info(pj.presets.ford_explorer("hybrid"), pj.Condition(vx=25.0))
    assert np.isnan(info.delta_c) and int(info.event) == pj.ContinuationEvent.NO_FOLD


def test_fiala_with_both_axles_sliding_reports_the_edges_of_the_equilibrium_continuum():
    # two fully sliding Fiala axles with equal μ give l_f μF_zf = l_r μF_zr: ṙ ≡ 0 on a segment
    # of the equilibrium curve; the search must neither flood its slots nor leave the window
    eq = pj.equilibria(pj.presets.ford_explorer("fiala"), pj.Condition(vx=25.0))
    pts = np.asarray(eq.points)[np.asarray(eq.valid)]
    assert len(pts) == 3
    np.testing.assert_allclose(pts[0], -pts[2], atol=1e-12)
    np.testing.assert_allclose(pts[1], 0.0, atol=1e-12)


def test_unknown_tire_kind_is_named():
    with pytest.raises(ValueError, match="tire must be one of .* got 'slick'"):
        pj.presets.ford_explorer("slick")


# -- the preset table of the atlas spec ----------------------------------------------------------

EXAMPLE_ARGUMENTS = {"commonroad": {"vehicle_id": 1}}
"""[vehicle] keys for the presets whose function has required arguments."""
OPTIONAL_PACKAGES = {"commonroad": "vehiclemodels"}
"""Presets that need a package outside pendjax's dependencies."""


def _toml(value) -> str:
    return json.dumps(value) if isinstance(value, str) else repr(value)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_a_spec_accepts_builds_a_model(name):
    args = EXAMPLE_ARGUMENTS.get(name, {})
    required = [p.name for p in inspect.signature(PRESETS[name]).parameters.values()
                if p.default is inspect.Parameter.empty and p.name not in args]
    assert not required, f"give example arguments {required} of preset {name!r} in EXAMPLE_ARGUMENTS"
    if name in OPTIONAL_PACKAGES:
        pytest.importorskip(OPTIONAL_PACKAGES[name])
    text = (f'[vehicle]\npreset = "{name}"\n' + "".join(f"{k} = {_toml(v)}\n" for k, v in args.items())
            + "[sweep.one]\nvx = 25.0\n")
    model = parse_spec(text).model()
    assert isinstance(model, pj.RearSlipModel)
    assert model.vehicle.m > 0 and model.front is not None and model.rear is not None


def test_the_paper_preset_is_the_calibrated_car_and_a_spec_can_name_it():
    spec = parse_spec('[vehicle]\npreset = "ford_explorer_paper"\n[sweep.one]\nvx = 25.0\n')
    built, direct = spec.model(), pj.presets.ford_explorer_paper()
    assert float(built.vehicle.lf) == float(direct.vehicle.lf)
    assert float(built.rear.mu_s) == float(direct.rear.mu_s) != float(direct.front.mu_s)


def test_default_atlas_uses_the_calibrated_car_and_sweeps_delta_past_delta_c():
    spec = load_spec(ROOT / "atlas" / "paper.toml")
    assert spec.vehicle["preset"] == "ford_explorer_paper"
    record = json.loads((ROOT / "pendjax" / "presets_data" / "ford_explorer_paper.json").read_text())
    delta_c = record["provenance"]["delta_c_rad"]
    delta = spec.sweep("delta").values["delta"]
    inside, outside = delta[np.abs(delta) < delta_c], delta[np.abs(delta) > delta_c]
    # both sides, with values just inside and beyond ±δ_c, so Fig. 6(a) shows the region closing
    for side in (-1, 1):
        assert np.any(side * outside > 0) and np.any(side * inside > 0)
        assert np.min(np.abs(side * outside[side * outside > 0] - delta_c)) < 0.005
        assert np.min(np.abs(delta_c - side * inside[side * inside > 0])) < 0.005
    # chunks are full but for load_shift's 31 nodes (0.015 apart, so that -0.3, -0.15, 0 and
    # 0.15 stay nodes): one padded slot in the whole build
    padded = {s.name: -s.size % spec.numerics.chunk for s in spec.sweeps if s.name != "full"}
    assert padded == {"delta": 0, "vx": 0, "slip": 0, "load_shift": 1}
