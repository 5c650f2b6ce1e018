"""The C export (`pendjax atlas export ATLAS --c DIR`, `pendjax.atlas.export_c`): compiled with the
system C compiler in ISO C99 with every warning an error, at -O0 and -O2, it answers random queries
inside and outside each sweep (NaN, ±inf, nodes, fixed axes off their value) with Lookup's status,
labels, margins and UNDECIDED shares in every out_of_range mode and with the sweep chosen (the
synthetic, random and two-interval atlases of tests/helpers.py; the tiny atlas, slow); its
labels follow `Label`; its provenance is the atlas's; docs/atlas-format.md's example compiles and
answers as Lookup; an operation without a C translation stops the export with its name; the CLI
refuses to write over its input."""

from __future__ import annotations

import enum
import json
import os
import re
import subprocess

import numpy as np
import pytest

import c_export as ce
from helpers import INTERVALS_SPEC, interval_columns, write_atlas, write_random, write_synthetic
from pendjax.atlas import export_c, scalar
from pendjax.atlas.lookup import Lookup, read_sweeps
from pendjax.atlas.store import open_atlas
from pendjax.cli import main

needs_cc = pytest.mark.skipif(ce.compiler() is None, reason="no C compiler (cc, gcc, clang) on "
                              "PATH: the C export cannot be compiled here")

ATLASES = {"synthetic": write_synthetic, "random": write_random,
           "intervals": lambda p: write_atlas(p, INTERVALS_SPEC, interval_columns)}


def check(atlas, folder, n: int, seed: int, optimise=("-O0", "-O2")) -> None:
    """The C answers of `n` random queries per sweep and mode (and with the sweep chosen) equal
    Lookup's, for the driver compiled at each of `optimise`."""
    lookup, rng = Lookup.open(atlas), np.random.default_rng(seed)
    exes = [ce.build(atlas, folder / o, optimise=o) for o in optimise]
    for k, (name, meta) in enumerate(lookup.metas.items()):
        q, statuses = ce.queries(meta, n, rng), set()
        for mode in ce.MODES:
            ref = ce.expected(lookup, name, mode, q)
            auto = ce.expected(lookup, None, mode, q)
            statuses |= set(ref["status"]) | set(auto["status"])
            for exe in exes:
                assert ce.mismatches(ce.answer(exe, k, mode, q), ref) == dict.fromkeys(
                    ("status", "label", "sweep", "confident", "margin", "undecided", "error", "bitwise"), 0), (exe, name,
                                                                                         mode)
                assert ce.mismatches(ce.answer(exe, ce.AUTO, mode, q), auto)["label"] == 0
        assert {ce.STATUS["OK"], ce.STATUS["OUT_OF_RANGE"]} <= statuses  # inside and outside


@needs_cc
@pytest.mark.parametrize("kind", ATLASES)
def test_the_compiled_export_answers_as_lookup(kind, tmp_path):
    atlas = ATLASES[kind](tmp_path / f"{kind}.h5")
    check(atlas, tmp_path, 600, seed=len(kind))


@needs_cc
@pytest.mark.slow
def test_the_tiny_atlas_exports_with_its_answers(tiny_copy, tmp_path):
    check(tiny_copy, tmp_path, 2000, seed=7, optimise=("-O2",))  # atlas/tiny.toml, tests/conftest.py


@needs_cc
def test_a_chosen_sweep_subset_answers_as_a_lookup_of_those_sweeps(tmp_path):
    atlas = write_random(tmp_path / "random.h5")
    exe = ce.build(atlas, tmp_path, ["uneven", "vx"])
    header = (tmp_path / "pjx_atlas.h").read_text()
    assert "PJX_SWEEP_VX = 0" in header and "PJX_SWEEP_UNEVEN = 1" in header  # the atlas's order
    assert "PJX_SWEEP_FULL" not in header
    sweeps = read_sweeps(atlas)
    lookup = Lookup({k: sweeps[k] for k in ("vx", "uneven")})
    q = ce.queries(lookup.metas["uneven"], 600, np.random.default_rng(3))
    for mode in ce.MODES:
        assert ce.mismatches(ce.answer(exe, ce.AUTO, mode, q),
                             ce.expected(lookup, None, mode, q))["bitwise"] == 0


def test_the_label_enum_is_generated_from_label(tmp_path, monkeypatch):
    """A label added to `pendjax.conventions.Label` appears in the header with its code."""
    atlas = write_synthetic(tmp_path / "a.h5")
    extended = enum.IntEnum("Label", {**{m.name: int(m) for m in export_c.Label},
                                      "LIMIT_CYCLE": 3})
    monkeypatch.setattr(export_c, "Label", extended)
    export_c.export(atlas, tmp_path, ["vx"])
    header = (tmp_path / "pjx_atlas.h").read_text()
    found = dict(re.findall(r"PJX_LABEL_(\w+) = (-?\d+)", header))
    assert found == {m.name: str(int(m)) for m in extended}
    assert found["LIMIT_CYCLE"] == "3" and found["INVALID"] == "-5"


@needs_cc
def test_the_provenance_is_the_atlas(tmp_path):
    """In the header's macro and comment and, read back from the compiled program, the JSON
    constant; text that C would misread (quotes, trigraphs, a comment's end, non-ASCII) too."""
    atlas = write_synthetic(tmp_path / "a.h5")
    export_c.export(atlas, tmp_path, prefix="car")
    header = (tmp_path / "car_atlas.h").read_text()
    with open_atlas(atlas) as f:
        sha, versions = f.attrs["spec_sha256"], f.versions
    assert f'#define CAR_SPEC_SHA256 "{sha}"' in header and f"spec_sha256: {sha}" in header
    assert json.loads(printed(tmp_path, "car", "car_provenance")) == {
        "atlas": "a.h5", **{k: f.attrs[k] for k in export_c.PROVENANCE}, "versions": versions,
        "exported_by": export_c.__version__, "sweeps": ["vx", "slip", "full"]}
    title = 'a "car" ??= */ \\ β-atlas ???/\n\x01 end'
    texts = export_c.emit(read_sweeps(atlas, "vx"), {"title": title}, prefix="odd")
    for name, text in zip(export_c.file_names("odd"), texts):
        (tmp_path / name).write_text(text)
    assert json.loads(printed(tmp_path, "odd", "odd_provenance")) == {"title": title}


def printed(folder, prefix: str, constant: str) -> str:
    """What a program linked with the export `prefix` in `folder` prints of a string `constant`."""
    (folder / "main.c").write_text(f'#include <stdio.h>\n#include "{prefix}_atlas.h"\n'
                                   f"int main(void) {{ fputs({constant}, stdout); return 0; }}\n")
    exe = folder / "main"
    subprocess.run([ce.compiler(), *ce.FLAGS, "-I", str(folder), "-o", str(exe),
                    str(folder / "main.c"), str(folder / f"{prefix}_atlas.c"), "-lm"], check=True)
    return subprocess.run([str(exe)], capture_output=True, check=True, text=True).stdout


def test_an_operation_without_a_c_translation_stops_the_export():
    trace = scalar._Trace()
    x = trace.argument("beta_r")
    trace.outputs = (trace.emit(f"{x.name} ** 2"),)
    with pytest.raises(export_c.ExportError, match=r"operation BinOp \(beta_r \*\* 2\)"):
        export_c._Translation(trace, export_c._Tables("pjx"), 0, "pjx")
    trace.outputs = (trace.emit(f"{x.name} // 2.0"),)
    with pytest.raises(export_c.ExportError, match=r"beta_r // 2\.0"):
        export_c._Translation(trace, export_c._Tables("pjx"), 0, "pjx")


@needs_cc
def test_the_cli_writes_the_files_and_never_over_its_input(tmp_path, capsys):
    atlas = write_synthetic(tmp_path / "a.h5")
    out = tmp_path / "c"
    assert main(["atlas", "export", str(atlas), "--c", str(out), "--sweep", "vx"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["pjx_atlas.c", "pjx_atlas.h"]
    subprocess.run([ce.compiler(), *ce.FLAGS, "-c", str(out / "pjx_atlas.c"), "-o",
                    str(tmp_path / "a.o")], check=True)
    os.link(atlas, tmp_path / "pjx_atlas.h")  # the atlas by another name
    for argv, fragment in (([ "--c", str(tmp_path)], "is the input"),
                           (["--c", str(atlas)], "is a file; give a folder"),
                           (["--c", str(out), "--sweep", "nope"], "no sweep 'nope'"),
                           (["--c", str(out), "--prefix", "9x"], "not a C identifier")):
        capsys.readouterr()
        assert main(["atlas", "export", str(atlas), *argv]) == 2
        err = capsys.readouterr().err
        assert err.startswith("pendjax: error: ") and fragment in err and err.count("\n") == 1
    assert not (tmp_path / "pjx_atlas.c").exists()


@needs_cc
def test_the_documented_example_compiles_and_answers_as_lookup(tmp_path):
    """docs/atlas-format.md §5's C example, in a main that prints its status and answer."""
    from helpers import ROOT

    text = (ROOT / "docs" / "atlas-format.md").read_text()
    example = re.search(r"## 5\. The C export.*?```c\n(.*?)```", text, re.S).group(1)
    atlas = write_synthetic(tmp_path / "a.h5")
    export_c.export(atlas, tmp_path)
    (tmp_path / "main.c").write_text(
        "#include <stdio.h>\n" + example.split("\n", 1)[0] + "\nint main(void)\n{\n"
        + example.split("\n", 1)[1] + '    printf("%d %d %.17g", status, a.label, a.margin);\n'
        "    return 0;\n}\n")
    exe = tmp_path / "main"
    subprocess.run([ce.compiler(), *ce.FLAGS, "-O2", "-I", str(tmp_path), "-o", str(exe),
                    str(tmp_path / "main.c"), str(tmp_path / "pjx_atlas.c"), "-lm"], check=True)
    status, label, margin = subprocess.run([str(exe)], capture_output=True, text=True,
                                           check=True).stdout.split()
    want = Lookup.open(atlas).classify(0.05, 0.2, delta=0.0, vx=25.0, slip_f=0.0, slip_r=0.0,
                                       load_shift=0.0)
    assert (int(status), int(label), float(margin)) == (0, int(want.label), want.margin)


def test_a_sweep_with_a_parameter_axis_is_refused_naming_it(tmp_path, capsys):
    from atlas_files import write_fake_sensitivity
    from helpers import ROOT

    tiny = (ROOT / "atlas" / "tiny.toml").read_text()
    text = tiny[: tiny.index("[sweep.")] + ('[sweep.lf]\n"vehicle.lf" = [1.1, 1.5]\n'
                                           '[sweep.v]\nvx = [20.0, 30.0]\n')
    atlas = tmp_path / "lf.h5"
    write_fake_sensitivity(atlas, text)
    with pytest.raises(export_c.ExportError, match=r"sweep 'lf' has the parameter axis "
                       r"'vehicle\.lf': the C export answers the five condition axes only"):
        export_c.export(atlas, tmp_path / "c")
    assert not (tmp_path / "c").exists()
    assert main(["atlas", "export", str(atlas), "--c", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pendjax: error: ") and "'vehicle.lf'" in err and err.count("\n") == 1
    assert main(["atlas", "export", str(atlas), "--c", str(tmp_path / "c"), "--sweep", "v"]) == 0
