"""What an atlas holds, from Python (`sweeps`, `conditions`), and results as xarray objects:
`Atlas/Lookup.to_xarray` match the file as xarray itself reads it, with units and decoded labels;
`Region.to_xarray` matches the region's arrays, with the atlas's variable names and units."""

import sys

import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

import pendjax as pj
from helpers import model_a
from pendjax import _xarray
from pendjax.atlas import store
from pendjax.atlas.contents import AxisValues
from pendjax.atlas.lookup import Lookup
from pendjax.conventions import EquilibriumKind, Label, Outcome
from helpers import write_synthetic

GRID = pj.StateGrid(beta_r=(-0.5, 0.5, 16), r=(-1.5, 1.5, 20))


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("xarray") / "synthetic.h5")


@pytest.fixture(scope="module", params=["lookup", "atlas"])
def opened(request, synthetic):
    return (Lookup if request.param == "lookup" else pj.Atlas).open(synthetic)


def test_sweeps_and_conditions_list_what_the_atlas_holds(opened):
    assert opened.sweeps == {"vx": ("vx",), "slip": ("slip_f",),
                             "full": ("delta", "vx", "slip_f", "slip_r", "load_shift")}
    c = opened.conditions("slip")
    assert list(c) == ["delta", "vx", "slip_f", "slip_r", "load_shift"]
    assert c.varying == ("slip_f",) and c.size == 2
    assert c.fixed == {"delta": 0.0, "vx": 25.0, "load_shift": 0.0}
    assert isinstance(c["slip_f"], AxisValues) and c["slip_f"].units == "1"
    np.testing.assert_array_equal(c["slip_f"].values, [0.0, 0.1])
    assert c["slip_r"].tied_to == "slip_f" and np.array_equal(np.asarray(c["slip_r"]), [0.0, 0.1])
    vx = opened.conditions("vx")["vx"]
    assert vx.units == "m/s" and len(vx) == 4 and repr(vx) == "vx: 4 values 10…40 m/s"
    text = repr(c)
    assert text.splitlines()[0] == "Conditions of sweep 'slip': 2 conditions, varying slip_f"
    assert "slip_r     = slip_f (tied)" in text and "vx         = 25 m/s" in text
    with pytest.raises(ValueError, match="no sweep 'nope' in this atlas; it has vx, slip, full"):
        opened.conditions("nope")


def test_to_xarray_matches_the_file_as_xarray_reads_it(opened, synthetic):
    for group in opened.groups:
        raw = xr.open_dataset(synthetic, engine="h5netcdf", group=group)
        ds = opened.to_xarray(group, decode=False)
        for name in raw.variables:
            if name in ("done", "critical_done"):
                assert name not in ds
                continue
            assert ds[name].dims == raw[name].dims, name
            np.testing.assert_array_equal(ds[name].values, raw[name].values, err_msg=name)
            assert ds[name].attrs["units"] == raw[name].attrs["units"], name
            if "flag_values" in raw[name].attrs:
                np.testing.assert_array_equal(ds[name].attrs["flag_values"],
                                              raw[name].attrs["flag_values"])
                assert ds[name].attrs["flag_meanings"] == raw[name].attrs["flag_meanings"]
        assert ds.attrs["sweep"] == group
        raw.close()


def test_to_xarray_decodes_labels_kinds_and_masks(opened, synthetic):
    ds = opened.to_xarray("vx")
    codes = opened.to_xarray("vx", decode=False)
    with store.open_atlas(synthetic) as f:
        labels, exists = f["vx"].read("labels"), f["vx"].read("exists").astype(bool)
        kind = f["vx"].read("eq_kind")
    assert ds.label.dims == ("delta", "vx", "slip_f", "slip_r", "load_shift", "beta_r", "r")
    stable = ds.label.values == "STABLE"
    np.testing.assert_array_equal(stable, labels >= 0)
    gone = ~exists[..., None, None] & (labels < 0)
    np.testing.assert_array_equal(ds.label.values == "NO_STABLE_REGION", gone)
    assert set(np.unique(ds.label.values)) <= {m.name for m in Label}
    np.testing.assert_array_equal([Label[n] for n in ds.label.values.ravel()],
                                  codes.label.values.ravel())
    assert codes.label.attrs["flag_meanings"].split()[0] == "stable"
    np.testing.assert_array_equal([EquilibriumKind[n] for n in ds.eq_kind.values.ravel()],
                                  kind.ravel())
    assert ds.exists.dtype == bool and codes.exists.dtype == np.int8
    assert ds.r_hi.attrs["units"] == "rad/s" and ds.vx.attrs["units"] == "m/s"
    assert ds.beta_r.attrs["long_name"] == "rear-axle side slip angle"
    assert float(ds.squeeze().sel(vx=20.0).r_hi.isel(beta_r=0)) == \
        pytest.approx(float(ds.r_hi.values[0, 1, 0, 0, 0, 0]))


def test_to_xarray_of_every_sweep_is_a_datatree(opened, synthetic):
    tree = opened.to_xarray()
    assert isinstance(tree, xr.DataTree) and set(tree.children) == {"vx", "slip", "full"}
    assert tree.attrs["format"] == store.FORMAT and tree.attrs["format_version"] == 7
    assert "slip_r" in tree["slip"].coords and tree["slip"].slip_r.dims == ("slip_f",)
    one = Lookup.open(synthetic, group="slip")
    assert set(one.to_xarray().children) == {"slip"}
    with pytest.raises(ValueError, match="no sweep 'vx'"):
        one.to_xarray("vx")


def test_region_to_xarray_matches_the_arrays_and_units():
    cond = pj.Condition(vx=jnp.array([15.0, 25.0, 35.0]), delta=0.01)
    region = pj.stable_region(model_a(), cond, GRID)
    ds = region.to_xarray(cond)
    assert ds.labels.dims == ("vx", "beta_r", "r") and ds.area.dims == ("vx",)
    np.testing.assert_array_equal(ds.vx.values, [15.0, 25.0, 35.0])
    assert ds.delta.dims == () and float(ds.delta) == 0.01 and ds.delta.attrs["units"] == "rad"
    np.testing.assert_array_equal(ds.beta_r.values, GRID.axes()[0])
    np.testing.assert_array_equal(ds.r.values, GRID.axes()[1])
    np.testing.assert_array_equal(ds.labels.values, np.asarray(region.labels))
    for name, field in [("r_lo", region.summary.r_lo), ("r_hi", region.summary.r_hi), ("area", region.summary.area),
                        ("interval_lo", region.summary.intervals[..., 0]),
                        ("eq_beta_r", region.equilibria.points[..., 0]),
                        ("eq_eig_im", region.equilibria.eigvals.imag)]:
        np.testing.assert_array_equal(ds[name].values, np.asarray(field), err_msg=name)
    np.testing.assert_array_equal(ds.n_undecided.values, np.asarray(region.summary.counts[..., 2]))
    np.testing.assert_array_equal(ds.label.values == "STABLE", np.asarray(region.stable))
    kinds = np.asarray(region.equilibria.kind)
    np.testing.assert_array_equal([EquilibriumKind[n] for n in ds.eq_kind.values.ravel()],
                                  kinds.ravel())
    codes = region.to_xarray(cond, decode=False)
    np.testing.assert_array_equal(codes.eq_kind.values, kinds)
    assert codes.label.attrs["flag_meanings"].startswith("stable unstable_region_exists")
    assert codes.labels.attrs["flag_meanings"].startswith("diverged undecided not_computed "
                                                          "limit_cycle slot_0")
    np.testing.assert_array_equal(ds.n_limit_cycle.values, np.asarray(region.summary.counts[..., 3]))
    # the atlas's names, units and long names
    for name in ds.data_vars:
        if name in store.VARIABLES:
            assert ds[name].attrs["units"] == store.VARIABLES[name].units, name
            assert ds[name].attrs["long_name"] == store.VARIABLES[name].long_name, name
    assert ds.r_hi.attrs["units"] == "rad/s" and ds.area.attrs["units"] == "rad^2/s"
    # without the condition: generic batch dims; one condition: no batch dim
    assert region.to_xarray().labels.dims == ("condition_0", "beta_r", "r")
    one = pj.stable_region(model_a(), pj.Condition(vx=25.0), GRID)
    single = one.to_xarray(pj.Condition(vx=25.0))
    assert single.labels.dims == ("beta_r", "r") and float(single.vx) == 25.0
    assert int((single.label == "STABLE").sum()) == int(one.summary.counts[0])


def test_region_variables_are_those_of_the_atlas_format():
    for name, (units, long_name) in _xarray.REGION_VARIABLES.items():
        assert (units, long_name) == (store.VARIABLES[name].units, store.VARIABLES[name].long_name)
    assert int(Outcome.UNDECIDED) == int(Label.UNDECIDED)  # grid_labels relies on it


def test_batch_dims_follow_the_condition_fields():
    grid = np.meshgrid(np.array([10.0, 20.0]), np.array([0.0, 0.05, 0.1]), indexing="ij")
    cond = pj.Condition(vx=grid[0], slip_f=grid[1], slip_r=grid[1])
    dims, coords = _xarray._batch_coords((2, 3), cond)
    assert dims == ("vx", "slip_f")
    assert coords["slip_r"][0] == ("slip_f",) and coords["load_shift"][0] == ()
    with pytest.raises(ValueError, match="does not broadcast"):
        _xarray._batch_coords((4,), pj.Condition(vx=jnp.ones(3)))


def test_missing_xarray_is_a_clear_error(opened, monkeypatch):
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(ImportError, match=r"to_xarray needs xarray.*pip install .xarray>=2024.10."):
        opened.to_xarray("vx")
