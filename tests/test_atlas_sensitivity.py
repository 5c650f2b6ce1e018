"""Sensitivity atlases (issue 34, item 3): the derivatives of the stored surfaces with respect to
named model parameters, stored per condition with their elasticities (format version 7).

Checked against independent results: central finite differences of two separate builds (the
parameter moved in the spec text, well below the change that moves a grid point across the
boundary: the labels of the two builds are equal), and the single-condition
`pendjax.sensitivity.sensitivity` of the same quantity."""

import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from pendjax.atlas import build as atlas_build
from pendjax.atlas import store
from pendjax.atlas.errors import SpecError
from pendjax.atlas.spec import parse_spec
from atlas_files import assert_same_contents, write_fake_sensitivity
from helpers import LF, REAR_MU, ROOT, sensitivity_spec

MU, L_F = 0.9, 1.3
"""The spec's rear μ and l_f (m)."""
REL = 1e-4
"""Relative step of the central differences (each build moves one parameter by ±REL·p)."""


def built(path, text):
    atlas_build.build_atlas(parse_spec(text), path, progress=False)
    return path


def squeezed(sweep, name):
    """A variable with the sweep's fixed condition dims dropped (vx first)."""
    data = sweep.read(name)
    dims = store.VARIABLES[name].dimensions(sweep.dims) if name in store.VARIABLES else sweep.dims
    keep = tuple(i for i, d in enumerate(dims) if d not in sweep.dims or d == "vx")
    return data.reshape(tuple(data.shape[i] for i in keep))


@pytest.fixture(scope="module")
def atlas(tmp_path_factory):
    """A sensitivity atlas over v_x ∈ {15, 25} m/s with the rear μ and l_f."""
    d = tmp_path_factory.mktemp("sensitivity")
    spec = d / "sens.toml"
    spec.write_text(sensitivity_spec())
    return spec, built(d / "sens.h5", sensitivity_spec())


def test_a_bad_parameter_name_is_refused_naming_it():
    with pytest.raises(SpecError, match=r"sweep\.v\.sensitivity\.parameters\[1\]: unknown model "
                       r"parameter 'rear\.mux'.*rear\.mu"):
        parse_spec(sensitivity_spec(parameters=(LF, "rear.mux")))
    with pytest.raises(SpecError, match=r"sweep\.v\.sensitivity: sensitivity datasets need "
                       r"numerics\.method = 'both'.*'refine'"):
        parse_spec(sensitivity_spec(method="refine"))
    with pytest.raises(SpecError, match=r"parameters\[1\]: 'vehicle\.lf' is listed twice"):
        parse_spec(sensitivity_spec(parameters=(LF, LF)))
    with pytest.raises(SpecError, match=r"unknown key 'sweep\.v\.sensitivity\.params'"):
        parse_spec(sensitivity_spec().replace("parameters =", "params ="))


@pytest.mark.slow
def test_the_datasets_round_trip_with_units_record_and_xarray(atlas):
    spec_path, path = atlas
    spec = parse_spec(spec_path.read_text())
    with store.open_atlas(path) as f:
        s = f["v"]
        record = s.sensitivity
        assert [p["path"] for p in record] == [REAR_MU, LF]
        assert [p["value"] for p in record] == [MU, L_F]
        assert [p["units"] for p in record] == ["1", "m"]
        assert s.read("d_area").shape == s.shape + (2,)
        assert s.read("d_r_hi").shape == s.shape + (24, 2)
        assert s.units("d_area") == "rad^2/s per unit of the parameter"
        area, r_hi, d_area = (squeezed(s, k) for k in ("area", "r_hi", "d_area"))
        e_area, e_r_hi, d_r_hi = (squeezed(s, k) for k in ("e_area", "e_r_hi", "d_r_hi"))
        dc, d_dc, e_dc = (squeezed(s, k) for k in ("delta_c", "d_delta_c", "e_delta_c"))
    p = np.array([MU, L_F])
    np.testing.assert_allclose(e_area, p * d_area / area[:, None], rtol=1e-12)
    np.testing.assert_allclose(e_dc, p * d_dc / dc[:, None], rtol=1e-12)
    np.testing.assert_allclose(e_r_hi, p * d_r_hi / r_hi[..., None], rtol=1e-12)
    assert np.all(np.isnan(d_r_hi[np.isnan(r_hi)]))          # no surface, no derivative
    assert np.all(np.isfinite(d_area)) and np.all(np.isfinite(d_dc))
    # the stored surfaces are those the derivatives belong to (computed again for one chunk)
    task = next(t for t in atlas_build.chunk_tasks(spec) if t.job == "region" and t.index[0] == 1)
    again = atlas_build.run_task(spec.bundle(), task)
    i = int(task.index[0])
    np.testing.assert_allclose(again["sens_area"], area[i:i + 1], rtol=1e-12)
    np.testing.assert_allclose(again["sens_r_hi"], r_hi[i:i + 1], rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(again["d_area"], d_area[i:i + 1])
    from pendjax.atlas.contents import to_xarray   # it names the parameters along wrt

    x = to_xarray(path, ["v"], "v")
    assert list(x["parameter"].values) == [REAR_MU, LF]
    assert x["d_r_hi"].dims[-2:] == ("beta_r", "wrt")
    np.testing.assert_array_equal(x["d_area"].squeeze().values, d_area)


@pytest.mark.slow
def test_the_stored_derivatives_match_central_differences_of_two_builds(atlas, tmp_path):
    """∂area/∂μ_rear and ∂δ_c/∂l_f at v_x = 25 m/s within 2 % of (s(p + h) − s(p − h))/2h, each
    s a separate plain build (the parameter moved in the spec text); also ∂area/∂l_f and
    ∂δ_c/∂μ_rear. The labels of the builds are equal: the step moves no grid point."""
    _, path = atlas
    with store.open_atlas(path) as f:
        d_area, d_dc = squeezed(f["v"], "d_area")[1], squeezed(f["v"], "d_delta_c")[1]
        labels = squeezed(f["v"], "labels")[1]
    for k, (name, kwargs) in enumerate(((REAR_MU, "mu"), (LF, "lf"))):
        p = {"mu": MU, "lf": L_F}[kwargs]
        h = REL * p
        got = {}
        for sign in (1, -1):
            text = sensitivity_spec(vx="[25.0]", parameters=(), **{kwargs: p + sign * h})
            with store.open_atlas(built(tmp_path / f"{kwargs}{sign}.h5", text)) as f:
                s = f["v"]
                np.testing.assert_array_equal(squeezed(s, "labels")[0], labels)
                got[sign] = (float(squeezed(s, "area")[0]), float(squeezed(s, "delta_c")[0]))
        fd_area = (got[1][0] - got[-1][0]) / (2 * h)
        fd_dc = (got[1][1] - got[-1][1]) / (2 * h)
        assert d_area[k] == pytest.approx(fd_area, rel=0.02), name
        assert d_dc[k] == pytest.approx(fd_dc, rel=0.02), name


@pytest.mark.slow
def test_the_stored_derivatives_equal_the_single_condition_sensitivity(atlas):
    import pendjax as pj
    from pendjax.options import ContinuationOptions
    from pendjax.sensitivity import (critical_steering_angle, region_area, sensitivity,
                                     sensitivity_table)

    spec_path, path = atlas
    spec = parse_spec(spec_path.read_text())
    values = spec.sweep("v").conditions([1])
    cond = pj.Condition(**{k: float(v[0]) for k, v in values.items()})
    model = spec.model()
    with store.open_atlas(path) as f:
        s = f["v"]
        stored = {k: squeezed(s, k)[1] for k in ("area", "d_area", "delta_c", "d_delta_c")}
    for quantity, value, grads in (
            (region_area(options=spec.numerics.region), "area", "d_area"),
            (critical_steering_angle(options=ContinuationOptions(window=spec.grid.window)),
             "delta_c", "d_delta_c")):
        sens = sensitivity(quantity, model, cond)
        rows = {r.name: r.gradient for r in sensitivity_table(sens)}
        assert float(sens.value) == pytest.approx(stored[value], rel=1e-10)
        np.testing.assert_allclose([rows[REAR_MU], rows[LF]], stored[grads], rtol=1e-8,
                                   err_msg=value)


@pytest.mark.slow
def test_a_killed_sensitivity_build_resumes_to_the_same_file(atlas, tmp_path):
    """Killed (SIGKILL, tests/faults.py) after its first chunk, the build resumes to the file an
    uninterrupted build wrote."""
    spec, ref = atlas
    out = tmp_path / "killed.h5"
    env = {**os.environ, "JAX_NUM_CPU_DEVICES": "2",
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    run = subprocess.run([sys.executable, str(ROOT / "tests" / "faults.py"), "chunk:1", "atlas",
                          "build", str(spec), "-o", str(out), "-q"], env=env,
                         capture_output=True, text=True)
    assert run.returncode == -9, run.stderr
    assert store.progress(atlas_build.part_path(out))[0] == 1
    atlas_build.build_atlas(spec, out, resume=True, progress=False)
    assert_same_contents(ref, out)


def test_a_damaged_sensitivity_record_is_refused(tmp_path):
    """A layout written with a sensitivity record opens; one whose record does not match its
    `wrt` axis is an AtlasError naming the group."""
    spec = parse_spec(sensitivity_spec())
    part = tmp_path / "a.h5.part"
    with store.AtlasWriter.create(part, atlas_build.layouts(spec, 2), spec_text=spec.text,
                                  spec_sha256=spec.sha256, intervals=2):
        pass
    with store.open_atlas(part, allow_incomplete=True) as f:
        assert [p["path"] for p in f["v"].sensitivity] == [REAR_MU, LF]
        assert "d_r_lo" in f["v"].variables and "e_delta_c_neg" in f["v"].variables
    from pendjax.atlas.store import integrity

    with h5py.File(part, "r+") as f:
        record = json.loads(f["v"].attrs["sensitivity"])
        f["v"].attrs["sensitivity"] = json.dumps(record[:1])
        integrity.seal(f["v"])
    with pytest.raises(store.AtlasError, match=r"damaged atlas, v: attribute 'sensitivity' lists "
                       r"1 parameters, the axis wrt holds 2"):
        store.open_atlas(part, allow_incomplete=True)


def test_a_plain_sweep_has_no_sensitivity_datasets(tmp_path):
    spec = parse_spec(sensitivity_spec(parameters=()))
    part = tmp_path / "a.h5.part"
    with store.AtlasWriter.create(part, atlas_build.layouts(spec, 2), spec_text=spec.text,
                                  spec_sha256=spec.sha256, intervals=2):
        pass
    with store.open_atlas(part, allow_incomplete=True) as f:
        assert f["v"].sensitivity is None
        assert not [v for v in f["v"].variables if v.startswith(("d_", "e_"))]


def test_stored_datasets_round_trip_and_info_lists_the_largest_elasticities(tmp_path):
    """A synthetic sensitivity atlas (random datasets) reads back bit for bit; `atlas info`'s
    text and JSON rank its (surface, parameter) pairs by median |elasticity|, with the largest
    one and where it is."""
    from pendjax.atlas import report

    path = tmp_path / "fake.h5"
    expected = write_fake_sensitivity(path, sensitivity_spec(vx="[15.0, 20.0, 25.0]"))
    with store.open_atlas(path) as f:
        s = f["v"]
        for job in ("region", "critical"):
            for name, want in expected[("v", job)].items():
                if name.startswith(("d_", "e_")):
                    np.testing.assert_array_equal(s.read(name).reshape(want.shape), want, name)
        e_area = expected[("v", "region")]["e_area"]
        text = report.describe(f)
        info = report.describe_json(f)["sweeps"][0]["sensitivity"]
    assert [p["path"] for p in info["parameters"]] == [REAR_MU, LF]
    rows = info["elasticities"]
    assert len(rows) == 10
    medians = [abs(r["median"]) for r in rows]
    assert medians == sorted(medians, reverse=True)
    area_mu = next(r for r in rows if (r["surface"], r["parameter"]) == ("area", REAR_MU))
    assert area_mu["median"] == pytest.approx(np.median(e_area[:, 0]), rel=1e-12)
    k = int(np.argmax(np.abs(e_area[:, 0])))
    assert area_mu["largest"] == e_area[k, 0]
    assert area_mu["at"] == f"vx = {[15, 20, 25][k]} m/s"
    edge = next(r for r in rows if r["surface"] == "r_hi")
    assert edge["count"] == 3 * 23 and ", beta_r = " in edge["at"]   # column 0: NaN
    assert f"sensitivity to {REAR_MU} = 0.9, {LF} = 1.3 m" in text
    first = rows[0]
    assert f"    {first['surface']:<12}{first['parameter']:<22}{first['median']:>+9.3g}" in text


def test_atlas_plot_draws_the_map_of_d_r_hi(tmp_path):
    """`atlas plot --sensitivity` writes one map of ∂r_hi/∂p per parameter of each sweep with
    sensitivity datasets: the stored values, NaN (grey) in column 0; a plain sweep is refused."""
    import matplotlib

    matplotlib.use("Agg")
    from pendjax.atlas import plot
    from pendjax.cli import main

    path = tmp_path / "fake.h5"
    expected = write_fake_sensitivity(path, sensitivity_spec(vx="[15.0, 20.0, 25.0]"))
    with store.open_atlas(path) as f:
        beta_r, values, label, d, record = plot.sensitivity_map(f["v"])
        fig = plot.plot_sensitivity(f["v"])
    np.testing.assert_array_equal(d, np.moveaxis(expected[("v", "region")]["d_r_hi"], -1, 0))
    np.testing.assert_array_equal(values, [15.0, 20.0, 25.0])
    assert [t for t in (ax.get_title() for ax in fig.axes) if t] == [f"∂r_hi/∂{REAR_MU}",
                                                                   f"∂r_hi/∂{LF}"]
    assert plot.text_overlaps(fig) == []
    assert main(["atlas", "plot", str(path), "--sensitivity", "-o", str(tmp_path), "-q"]) == 0
    assert (tmp_path / "fake_v_d_r_hi.png").stat().st_size > 0
    plain = tmp_path / "plain.h5"
    write_fake_sensitivity(plain, sensitivity_spec(vx="[15.0, 20.0]", parameters=()))
    with store.open_atlas(plain) as f, pytest.raises(store.AtlasError, match="no sensitivity"):
        plot.plot_sensitivity(f["v"])


def test_the_explorer_shows_d_r_hi_beside_the_label_map(tmp_path):
    """The page of a sensitivity atlas has, beside each node's label map, the plot of its
    ∂r_hi/∂p (the stored values; a slider move copies the node's, `pjx_node`); a plain sweep's
    page has none."""
    from bokeh.models import ColumnDataSource

    from pendjax.explore import page as explore_page
    from pendjax.explore.figures import js_library
    from pendjax.explore.nodes import SweepNodes
    from pendjax.atlas.lookup import Lookup

    path = tmp_path / "fake.h5"
    expected = write_fake_sensitivity(path, sensitivity_spec(vx="[15.0, 20.0, 25.0]"))
    d_r_hi = expected[("v", "region")]["d_r_hi"]
    doc = explore_page.explorer_document(path)
    sens = [m for m in doc.select({"type": ColumnDataSource}) if "d_1" in m.data]
    assert len(sens) == 1
    with store.open_atlas(path) as f:
        start = SweepNodes(f["v"], Lookup.open(path)).start()
    for k in range(2):
        got = np.array([np.nan if v is None else v for v in sens[0].data[f"d_{k}"]])
        np.testing.assert_array_equal(got, d_r_hi[start, :, k])
    store_rows = [m for m in doc.select({"type": ColumnDataSource}) if "d_r_hi" in m.data]
    assert len(store_rows) == 1 and len(store_rows[0].data["d_r_hi"]) == 3
    assert "s.sens.data = d" in js_library()   # pjx_node copies the node's values
    plain = tmp_path / "plain.h5"
    write_fake_sensitivity(plain, sensitivity_spec(vx="[15.0, 20.0]", parameters=()))
    doc = explore_page.explorer_document(plain)
    assert not [m for m in doc.select({"type": ColumnDataSource}) if "d_r_hi" in m.data]


# -- with a parameter axis, and in an adaptive sweep ----------------------------------------------


def _per_node(sweep, name, nodes: int):
    """A variable of a sweep that varies one dimension as (node,) or (node, values): its fixed
    dimensions (all of size 1) dropped, the rest (grid, `wrt`) flattened."""
    data = sweep.read(name).reshape(nodes, -1)
    return data[:, 0] if data.shape[1] == 1 else data


@pytest.mark.slow
def test_a_sensitivity_sweep_along_a_parameter_axis_differentiates_each_nodes_car(tmp_path):
    """The rear μ swept over μ ± h with the sensitivity datasets: at the middle node ∂area/∂μ and
    ∂δ_c/∂μ are the central differences of its neighbours (2 %), each node's elasticity uses its
    own μ, and the lower node's derivatives are the single-condition sensitivity of its car."""
    import pendjax as pj
    from pendjax.options import ContinuationOptions
    from pendjax.parampath import set_parameter
    from pendjax.sensitivity import (critical_steering_angle, region_area, sensitivity,
                                     sensitivity_table)

    h = REL * MU
    mus = [MU - h, MU, MU + h]
    text = sensitivity_spec(vx="[25.0]").replace("vx = [25.0]\n",
                                                 f'vx = [25.0]\n"{REAR_MU}" = {mus!r}\n', 1)
    spec = parse_spec(text)
    assert spec.sweep("v").paths == (REAR_MU,) and spec.sweep("v").sensitivity == (REAR_MU, LF)
    with store.open_atlas(built(tmp_path / "mu.h5", text)) as f:
        s = f["v"]
        got = {k: _per_node(s, k, 3) for k in ("labels", "area", "delta_c", "d_area", "e_area",
                                              "d_delta_c")}
    for k in (0, 2):
        np.testing.assert_array_equal(got["labels"][k], got["labels"][1])   # no grid point moved
    fd_area = (got["area"][2] - got["area"][0]) / (2 * h)
    fd_dc = (got["delta_c"][2] - got["delta_c"][0]) / (2 * h)
    assert got["d_area"][1, 0] == pytest.approx(fd_area, rel=0.02)
    assert got["d_delta_c"][1, 0] == pytest.approx(fd_dc, rel=0.02)
    for k, mu in enumerate(mus):   # e = (p/s)·d with the node's p (a base μ is off by 1e-4)
        assert got["e_area"][k, 0] == pytest.approx(got["d_area"][k, 0] * mu / got["area"][k],
                                                    rel=1e-12)
    model = set_parameter(spec.model(), REAR_MU, mus[0])
    cond = pj.Condition(delta=0.0, vx=25.0, slip_f=0.0, slip_r=0.0, load_shift=0.0)
    for quantity, grads in ((region_area(options=spec.numerics.region), "d_area"),
                            (critical_steering_angle(options=ContinuationOptions(
                                window=spec.grid.window)), "d_delta_c")):
        rows = {r.name: r.gradient for r in sensitivity_table(sensitivity(quantity, model, cond))}
        np.testing.assert_allclose([rows[REAR_MU], rows[LF]], got[grads][0], rtol=1e-8,
                                   err_msg=grads)


@pytest.mark.slow
def test_an_adaptive_sweep_stores_the_derivatives_of_its_inserted_nodes(tmp_path):
    """A sensitivity sweep over v_x ∈ {15, 25} m/s refined by one node: that node's ∂area/∂μ and
    ∂δ_c/∂μ are the central differences of two separate plain builds at its v_x (2 %)."""
    text = (sensitivity_spec() + '[sweep.v.refine]\naxes = ["vx"]\ntolerance = 1e-9\n'
            "max_nodes = 1\n")
    with store.open_atlas(built(tmp_path / "adaptive.h5", text)) as f:
        s = f["v"]
        vx = s.axis("vx")
        assert s.refinement is not None and vx.size == 3
        d_area, d_dc = _per_node(s, "d_area", 3), _per_node(s, "d_delta_c", 3)
        labels = _per_node(s, "labels", 3)
    assert np.all(np.isfinite(d_area)) and np.all(np.isfinite(d_dc))
    v = float(vx[1])
    assert 15.0 < v < 25.0
    h = REL * MU
    got = {}
    for sign in (1, -1):
        plain = sensitivity_spec(vx=f"[{v!r}]", parameters=(), mu=MU + sign * h)
        with store.open_atlas(built(tmp_path / f"mu{sign}.h5", plain)) as f:
            np.testing.assert_array_equal(squeezed(f["v"], "labels")[0].reshape(-1), labels[1])
            got[sign] = (float(squeezed(f["v"], "area")[0]), float(squeezed(f["v"], "delta_c")[0]))
    assert d_area[1, 0] == pytest.approx((got[1][0] - got[-1][0]) / (2 * h), rel=0.02)
    assert d_dc[1, 0] == pytest.approx((got[1][1] - got[-1][1]) / (2 * h), rel=0.02)
