"""RegionOptions nested by consumer: each program's input is made of whole parts, so every field
of a part reaches the program that reads it (a number as a traced leaf, a size in the cache key),
no program takes the whole options, and flat keywords are one routing rule over the parts'
fields."""

import dataclasses

import equinox as eqx
import jax
import pytest

import pendjax as pj
from pendjax.fastmath import EXACT, FAST
from pendjax.options import LabelOptions, PrepareOptions, QueueOptions, SummaryOptions
from pendjax.region import programs

from helpers import model_a

# a changed value for each field of each part (numbers traced, sizes static)
CHANGED = {
    PrepareOptions: dict(dt=0.02, horizon=(10.0, 2.0, 30.0), cert_radius=0.2, eq_scan=128,
                         separatrix=pj.SeparatrixOptions(steps=64)),
    QueueOptions: dict(lanes=96, steps_per_iter=3, group=32, margin=1e-2),
    LabelOptions: dict(coarse=2, guard=2, extend=1, point_jobs=1 << 10, max_jobs=1 << 12),
    SummaryOptions: dict(max_intervals=2),
}

PROGRAM_INPUTS = {PrepareOptions: lambda o: o.preparation(), QueueOptions: lambda o: o.passes(),
                  SummaryOptions: lambda o: o.summarising()}
"""The part each compiled program reads → that program's input (LabelOptions: the host's)."""


def program_key(tree):
    """What a jit cache and a traced program see of a pytree: its structure (static fields) and
    its leaves' values (traced)."""
    leaves, treedef = jax.tree.flatten(tree)
    return treedef, [float(x) for x in leaves]


def test_the_parts_name_every_field_the_table_changes():
    for cls, changes in CHANGED.items():
        assert set(changes) == {f.name for f in dataclasses.fields(cls)}, cls


@pytest.mark.parametrize("part,name", [(cls, name) for cls in PROGRAM_INPUTS
                                       for name in sorted(CHANGED[cls])])
def test_every_field_reaches_its_program_and_no_other(part, name):
    base = pj.RegionOptions()
    changed = base.replace(**{name: CHANGED[part][name]})
    for cls, program in PROGRAM_INPUTS.items():
        reached = program_key(program(changed)) != program_key(program(base))
        assert reached == (cls is part), (name, cls)
    if part is QueueOptions:  # both passes of "mixed" carry it
        for new, old in zip(changed.passes(), base.passes()):
            assert program_key(new) != program_key(old)


@pytest.mark.parametrize("name", sorted(CHANGED[LabelOptions]))
def test_the_labellers_fields_reach_no_compiled_program(name):
    base = pj.RegionOptions()
    changed = base.replace(**{name: CHANGED[LabelOptions][name]})
    for program in PROGRAM_INPUTS.values():
        assert program_key(program(changed)) == program_key(program(base)), name


class _Wider(eqx.Module):
    """A field a later change might add to a part: a size (static) and a number (traced)."""

    size: int = eqx.field(static=True, default=1)
    number: float = 0.5


@pytest.mark.parametrize("part", list(PROGRAM_INPUTS))
def test_a_field_added_to_a_part_reaches_its_program_with_no_list_to_extend(part):
    # the part extended by two fields no projection names: a size and a number
    wider = type(f"Wider{part.__name__}", (part, _Wider), {})
    name = {PrepareOptions: "prepare", QueueOptions: "queue", SummaryOptions: "summary"}[part]
    program = PROGRAM_INPUTS[part]
    base = program(pj.RegionOptions(**{name: wider()}))
    sized = program(pj.RegionOptions(**{name: wider(size=2)}))
    numbered = program(pj.RegionOptions(**{name: wider(number=0.25)}))
    assert jax.tree.structure(sized) != jax.tree.structure(base)        # in the cache key
    assert jax.tree.structure(numbered) == jax.tree.structure(base)     # traced, and it
    assert program_key(numbered) != program_key(base)                   # reaches the leaves


def test_numbers_are_traced_leaves_and_sizes_static():
    base = pj.RegionOptions()
    numbers = {"dt", "horizon", "cert_radius", "margin"}
    for cls, program in PROGRAM_INPUTS.items():
        for name, value in CHANGED[cls].items():
            if name == "separatrix":
                continue
            new, old = program(base.replace(**{name: value})), program(base)
            same_structure = jax.tree.structure(new) == jax.tree.structure(old)
            assert same_structure == (name in numbers), (name, cls)


def test_flat_keywords_are_the_nested_parts():
    flat = pj.RegionOptions(dt=0.02, horizon=(10.0, 2.0, 30.0), lanes=96, margin=1e-2, coarse=2,
                            extend=1)
    nested = pj.RegionOptions(prepare=PrepareOptions(dt=0.02, horizon=(10.0, 2.0, 30.0)),
                              queue=QueueOptions(lanes=96, margin=1e-2),
                              label=LabelOptions(coarse=2, extend=1))
    assert program_key(flat) == program_key(nested)
    # a flat keyword applies on top of the part given beside it; replace routes the same way
    both = pj.RegionOptions(label=LabelOptions(guard=2), extend=1)
    assert (both.label.guard, both.label.extend) == (2, 1)
    assert flat.replace(extend=3).label == LabelOptions(coarse=2, extend=3)
    with pytest.raises(TypeError, match="unknown option.*stride.*extend"):
        pj.RegionOptions(stride=2)
    with pytest.raises(ValueError, match="LabelOptions.guard"):
        pj.RegionOptions(guard=0)


def test_passes_of_each_precision():
    mixed = pj.RegionOptions().passes()
    assert [(p.precision, p.math) for p in mixed] == [("float32", FAST), ("float64", EXACT)]
    for precision, math in (("float64", EXACT), ("float32", FAST)):
        working, certifying = pj.RegionOptions(precision=precision).passes()
        assert working is certifying and (working.precision, working.math) == (precision, math)


def test_the_window_reaches_the_prepare_program_without_a_grid():
    options = pj.RegionOptions(grid=pj.StateGrid((-0.3, 0.4, 17), (-1.0, 2.0, 9)), method="both")
    prep = options.preparation()
    assert options.window == prep.window == pj.Window((-0.3, 0.4), (-1.0, 2.0))
    assert prep.separatrices
    # the resolution is not part of it: one prepare program serves every grid of a window
    finer = options.replace(grid=pj.StateGrid((-0.3, 0.4, 513), (-1.0, 2.0, 257)))
    assert program_key(finer.preparation()) == program_key(prep)
    # a window alone: no grid is made up to carry it into the program
    other = options.replace(window=((-0.2, 0.2), (-1.0, 1.0))).preparation(separatrices=False)
    assert other.window == pj.Window((-0.2, 0.2), (-1.0, 1.0)) and not other.separatrices


def test_window_and_grid_set_each_other_and_must_agree():
    window = pj.Window((-0.3, 0.3), (-1.0, 1.0))
    alone = pj.RegionOptions(window=((-0.3, 0.3), (-1, 1)))
    assert alone.window == window and alone.grid == pj.StateGrid((-0.3, 0.3, 256), (-1.0, 1.0, 256))
    grid = pj.StateGrid((-0.3, 0.3, 9), (-1.0, 1.0, 5))
    assert pj.RegionOptions(window, grid).grid == grid == pj.RegionOptions(grid=grid).grid
    # replace: a new window keeps the resolution, a new grid brings its window
    moved = alone.replace(grid=grid).replace(window=((-0.1, 0.1), (-2.0, 2.0)))
    assert moved.grid == pj.StateGrid((-0.1, 0.1, 9), (-2.0, 2.0, 5))
    assert moved.replace(grid=grid).window == window
    with pytest.raises(ValueError, match="grid spans.*not the window"):
        pj.RegionOptions(window=((-0.2, 0.2), (-1.0, 1.0)), grid=grid)
    with pytest.raises(TypeError, match="window must be a Window.*grid="):
        pj.RegionOptions(grid)  # the window comes first, as in the issue's spelling
    with pytest.raises(ValueError, match="Window.r must be"):
        pj.RegionOptions(window=((-0.2, 0.2), (1.0, -1.0)))


def test_refine_is_the_label_part_by_the_issues_name():
    part = LabelOptions(coarse=2, extend=1)
    assert pj.RegionOptions(refine=part) == pj.RegionOptions(label=part)
    assert pj.RegionOptions(refine=part).refine is pj.RegionOptions(refine=part).label
    assert pj.RegionOptions().replace(refine=part).label == part
    with pytest.raises(TypeError, match="both label= and refine="):
        pj.RegionOptions(label=part, refine=part)


def test_the_summary_program_compiles_once_across_other_parts():
    # the summary reads the grid and SummaryOptions only: a labeller change compiles no new
    # summary (it took the whole RegionOptions once, so any static field of any part keyed it)
    model, cond = model_a(), pj.Condition(vx=25.0)
    options = pj.RegionOptions(grid=pj.StateGrid((-0.5, 0.5, 9), (-1.5, 1.5, 9)))
    summarise = programs.LABEL_GRID["summarise"].jitted
    first = pj.stable_region(model, cond, options=options)
    before = summarise._cache_size()
    again = pj.stable_region(model, cond, options=options.replace(extend=2, guard=2))
    assert summarise._cache_size() == before
    assert again.summary.area.dtype == first.summary.area.dtype
