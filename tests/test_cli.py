"""The `pendjax` command line without an atlas: its query flags and help texts read the
vocabulary of `pendjax.conventions`."""

import pytest

from pendjax import conventions as cv
from pendjax.cli import ANGULAR, QUERY_ARGS, main


def test_query_flags_are_the_state_and_condition_axes():
    assert QUERY_ARGS == ("beta_r", "r") + cv.CONDITION_NAMES
    assert ANGULAR == ("beta_r", "r", "delta")  # the axes in rad or rad/s, scaled by --deg


def test_query_help_gives_each_axis_long_name_and_unit(capsys):
    with pytest.raises(SystemExit):
        main(["atlas", "query", "--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    for name in QUERY_ARGS:
        axis = cv.AXES[name]
        help_text = axis.long_name if axis.units == "1" else f"{axis.long_name}, {axis.units}"
        assert f"--{name.replace('_', '-')} X {help_text}" in text



# -- --version and --json ----------------------------------------------------------------------

import importlib.metadata  # noqa: E402
import json  # noqa: E402

import numpy as np  # noqa: E402

import pendjax  # noqa: E402
from pendjax.atlas.lookup import Lookup  # noqa: E402
from helpers import write_synthetic  # noqa: E402


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("cli") / "synthetic.h5")


def test_version_is_the_package_metadata(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"pendjax {importlib.metadata.version('pendjax')}"
    assert importlib.metadata.version("pendjax") == pendjax.__version__


def test_info_json_describes_the_atlas_as_lookup_sees_it(synthetic, capsys):
    assert main(["atlas", "info", str(synthetic), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    lookup = Lookup.open(synthetic)
    assert info["schema"] == "pendjax-atlas-info/1" and info["file"] == str(synthetic)
    assert info["format"] == "pendjax-atlas" and info["format_version"] == 7
    assert info["complete"] is True and info["conditions_written"] == info["conditions_total"]
    assert [s["name"] for s in info["sweeps"]] == list(lookup.groups)
    for s in info["sweeps"]:
        conditions = lookup.conditions(s["name"])
        assert tuple(s["varying"]) == lookup.sweeps[s["name"]] == conditions.varying
        for name, axis in s["axes"].items():
            assert axis["units"] == conditions[name].units
            assert axis["values"] == conditions[name].values.tolist()
            assert axis["size"] == len(conditions[name])
            assert axis.get("tied_to") == conditions[name].tied_to
        assert s["conditions"] == conditions.size
        assert s["grid"]["beta_r"]["units"] == "rad" and s["grid"]["r"]["units"] == "rad/s"
        assert s["area"]["units"] == "rad^2/s" and s["delta_c"] is None  # spec: critical = false
        assert set(s["counts"]) >= {"stable_equilibrium_exists", "undecided_points",
                                    "limit_cycle_points"}
    slip = info["sweeps"][1]
    assert slip["ties"] == {"slip_r": "slip_f"} and slip["axes"]["slip_r"]["tied_to"] == "slip_f"
    assert main(["atlas", "info", str(synthetic), "--json", "--spec"]) == 0
    assert "[sweep.vx]" in json.loads(capsys.readouterr().out)["spec_text"]


def test_query_json_matches_lookup(synthetic, capsys):
    lookup = Lookup.open(synthetic)
    assert main(["atlas", "query", str(synthetic), "--beta-r", "0.05", "--r", "0.2", "--vx", "22",
                 "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    answer = lookup.classify(0.05, 0.2, vx=22.0)
    label, margin = answer
    assert answer.confident and 0 < answer.error < margin
    assert got == {"label": label.name, "code": int(label), "margin": margin,
                   "margin_units": "rad/s", "error": answer.error, "confident": True, "sweep": "vx",
                   "query": {"beta_r": 0.05, "r": 0.2, "vx": 22.0},
                   "condition": {"delta": 0.0, "vx": 22.0, "slip_f": 0.0, "slip_r": 0.0, "load_shift": 0.0},
                   "clipped": [], "nominal": []}
    # no stable column: margin -inf is null in strict JSON; the label says why
    assert main(["atlas", "query", str(synthetic), "--beta-r", "0.45", "--r", "0.0", "--vx", "22",
                 "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["margin"] is None and got["label"] == lookup.classify(0.45, 0.0, vx=22.0).label.name


def test_query_csv_json_is_one_object_per_row(synthetic, tmp_path, capsys):
    samples = tmp_path / "samples.csv"
    samples.write_text("beta_r,r,vx\n0.05,0.2,22\n0.1,-1.4,30\n,0.1,20\n")
    out = tmp_path / "labels.jsonl"
    assert main(["atlas", "query", str(synthetic), "--csv", str(samples), "--json", "--out",
                 str(out)]) == 0
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    label, margin = Lookup.open(synthetic).classify(np.array([0.05, 0.1, np.nan]),
                                                    np.array([0.2, -1.4, 0.1]),
                                                    vx=np.array([22.0, 30.0, 20.0]))
    assert [r["label"] for r in rows] == [pendjax.Label(v).name for v in label]
    assert [r["code"] for r in rows] == label.tolist()
    assert rows[0]["margin"] == margin[0] and rows[2]["margin"] is None  # NaN input: INVALID
    assert rows[0]["beta_r"] == 0.05 and rows[2]["beta_r"] is None and rows[1]["vx"] == 30.0
    assert all(r["sweep"] == "vx" and r["margin_units"] == "rad/s" for r in rows)
    assert capsys.readouterr().out == ""
