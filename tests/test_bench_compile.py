"""scripts/bench_compile.py: its equation counter, its attribution of programs, its command line
(the benchmark itself is not run here: `make bench` runs it)."""

import importlib.util
import pathlib
import subprocess
import sys

import jax
from jax import lax

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "bench_compile.py"


def _load_script():
    spec = importlib.util.spec_from_file_location("bench_compile", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


bench = _load_script()


@jax.jit
def _double_sin(x):
    return lax.sin(x) * 2.0                       # sin, mul: 2


def _loop(x):
    def body(carry):
        i, y = carry
        # eq, convert_element_type (the predicate to a branch index), cond: 3; its branches:
        # sub (1) and the jit call (1) with its body (2)
        y = lax.cond(i == 1, _double_sin, lambda z: z - 1.0, y)
        return i + 1, y                           # add: 1

    return lax.while_loop(lambda c: c[0] < 3, body, (0, x))[1]   # while (1), its cond: lt (1)


def test_equations_are_counted_through_every_sub_jaxpr():
    x = jax.numpy.ones(3)
    body = 3 + 1 + (1 + 2) + 1
    assert bench.count_equations(jax.jit(_loop).trace(x).jaxpr) == 1 + 1 + body
    # the jaxpr of a call of the jitted function: one jit equation more
    assert bench.count_equations(jax.make_jaxpr(jax.jit(_loop))(x)) == 1 + 1 + 1 + body


def test_a_program_gets_one_row_per_signature_it_compiles():
    recorder = bench.Recorder()
    try:
        measured = recorder.wrap(_double_sin, "tests.double_sin")
        recorder.tire = "t"
        x = jax.numpy.arange(3.0)
        measured(x)
        measured(x)                               # compiled already: no row
        measured(jax.numpy.arange(4.0))           # a new shape: a second row
        jax.jit(lambda y: measured(y))(x)         # under a trace: not measured, no row
        recorder.tire = None
    finally:
        recorder.close()
    assert [r["program"] for r in recorder.rows] == ["tests.double_sin", "tests.double_sin #2"]
    assert [r["equations"] for r in recorder.rows] == [2, 2]
    assert all(r["compile_s"] > 0 for r in recorder.rows)
    assert not recorder.compiled_again            # each call found what its stages compiled


def test_help_runs():
    done = subprocess.run([sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert "--atlas" in done.stdout and "--tires" in done.stdout and "--json" in done.stdout
