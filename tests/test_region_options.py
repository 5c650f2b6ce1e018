"""RegionOptions nested by consumer: each program's input is made of whole parts, so every field
of a part reaches the program that reads it (a number as a traced leaf, a size in the cache key),
and flat keywords are one routing rule over the parts' fields."""

import dataclasses

import jax
import pytest

import pendjax as pj
from pendjax.fastmath import EXACT, FAST
from pendjax.options import LabelOptions, PrepareOptions, QueueOptions

# a changed value for each field of each part (numbers traced, sizes static)
CHANGED = {
    PrepareOptions: dict(dt=0.02, horizon=(10.0, 2.0, 30.0), cert_radius=0.2, eq_scan=128,
                         separatrix=pj.SeparatrixOptions(steps=64)),
    QueueOptions: dict(lanes=96, steps_per_iter=3, group=32, margin=1e-2),
    LabelOptions: dict(coarse=2, guard=2, extend=1, point_jobs=1 << 10, max_jobs=1 << 12),
}


def program_key(tree):
    """What a jit cache and a traced program see of a pytree: its structure (static fields) and
    its leaves' values (traced)."""
    leaves, treedef = jax.tree.flatten(tree)
    return treedef, [float(x) for x in leaves]


def test_the_parts_name_every_field_the_table_changes():
    for cls, changes in CHANGED.items():
        assert set(changes) == {f.name for f in dataclasses.fields(cls)}, cls


@pytest.mark.parametrize("name", sorted(CHANGED[PrepareOptions]))
def test_every_prepare_field_reaches_the_prepare_program(name):
    base = pj.RegionOptions()
    changed = base.replace(**{name: CHANGED[PrepareOptions][name]})
    assert program_key(changed.preparation()) != program_key(base.preparation())
    # and nothing the prepare program does not read changes its input
    for cls in (QueueOptions, LabelOptions):
        for other, value in CHANGED[cls].items():
            assert program_key(base.replace(**{other: value}).preparation()) == \
                program_key(base.preparation()), other


@pytest.mark.parametrize("name", sorted(CHANGED[QueueOptions]))
def test_every_queue_field_reaches_both_queue_passes(name):
    base = pj.RegionOptions()
    changed = base.replace(**{name: CHANGED[QueueOptions][name]})
    for new, old in zip(changed.passes(), base.passes()):
        assert program_key(new) != program_key(old)
    for cls in (PrepareOptions, LabelOptions):
        for other, value in CHANGED[cls].items():
            assert program_key(base.replace(**{other: value}).passes()) == \
                program_key(base.passes()), other


def test_numbers_are_traced_leaves_and_sizes_static():
    base = pj.RegionOptions()
    numbers = {"dt", "horizon", "cert_radius", "margin"}
    for cls, program in ((PrepareOptions, lambda o: o.preparation()),
                         (QueueOptions, lambda o: o.passes()[0])):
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
    assert prep.window == pj.Window((-0.3, 0.4), (-1.0, 2.0)) and prep.separatrices
    # the resolution is not part of it: one prepare program serves every grid of a window
    finer = options.replace(grid=pj.StateGrid((-0.3, 0.4, 513), (-1.0, 2.0, 257)))
    assert program_key(finer.preparation()) == program_key(prep)
    other = options.preparation(pj.Window((-0.2, 0.2), (-1.0, 1.0)), separatrices=False)
    assert other.window == pj.Window((-0.2, 0.2), (-1.0, 1.0)) and not other.separatrices
