"""What compiling a default atlas build costs, program by program (issue 32): equations, trace,
lower and compile seconds, for three tires; and the cold default atlas.

    .venv/bin/python scripts/bench_compile.py [--tires hybrid magic tir] [--atlas] [--json PATH]

For each tire the script runs, in this process, what one region chunk and one δ_c chunk of the
atlas spec (`--spec`, default atlas/paper.toml: its grid, options, dtype and chunk of 16
conditions) run in `pendjax atlas build`: `stable_region` on the spec's first region chunk
(prepare, the work queue in float32 and float64, the refinement levels, the summary, and the
small programs between them) and `critical_steering_info` on its first δ_c chunk, both sides.
Tires: "hybrid", the paper's car (`pj.presets.ford_explorer_paper()`, hybrid LuGre, the spec's
own vehicle); "magic", reference vehicle A with the Magic Formula of the README (B 10, C 1.9,
E 0.97, μ 1); "tir", vehicle A on the .tir Magic Formula of the README
(tests/data/tir/externdata_sample.tir). `jax.clear_caches()` runs before each tire, so each starts
as cold as a fresh process; within a tire, a function traced by an earlier program (the model's
field behind `traced_once`) is not traced again, as in the build.

How programs are attributed: before the run, every `jax.jit` function held by a pendjax module
(and the `jax.jit` inside each `tracestore.StoredProgram`, with the persistent caches off the only
path a call takes) is wrapped. A call that is not under a trace runs JAX's ahead-of-time stages
on its own arguments, `jitted.trace(*args)` → `.lower()` → `.compile()`, each timed on the wall
clock, then makes the call itself, which JAX serves from the caches those stages filled (checked:
a compile during the call is reported). A call whose stages compiled nothing new (its signature
was compiled before in this tire) adds no row. The equations are those of `traced.jaxpr` counted
recursively (`count_equations`). Programs compiled outside any wrapped call (eager operations,
library jits) are summed into one row "other" per tire from `jax.monitoring`'s trace, lowering
and backend-compile events. Later chunks of a build can compile variants the first chunk did not
(other refinement caps); the cold atlas row includes them. Persistent caches are off in this
process (PENDJAX_CACHE_DIR=off, `jax_enable_compilation_cache` false), so every compile is real.

`--atlas` also times `pendjax atlas build SPEC` in a fresh subprocess with an empty temporary
PENDJAX_CACHE_DIR (wall seconds from start to exit, Python's and JAX's start-up included; about a
minute on a quiet 2-core machine). The machine may be shared: the load average is printed at the
start and the end. Ratios: each program's share of its tire's compile seconds, and the prepare
program's equations against issue 32's target (`PREPARE_TARGET`).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import jax
import jax.extend.core as jcore

ROOT = pathlib.Path(__file__).resolve().parents[1]
TIR = ROOT / "tests" / "data" / "tir" / "externdata_sample.tir"
TIRES = ("hybrid", "magic", "tir")
PREPARE_TARGET = 6000
"""Issue 32's target for the prepare program of the paper's car, jaxpr equations."""

TRACE, LOWER, COMPILE = ("/jax/core/compile/jaxpr_trace_duration",
                         "/jax/core/compile/jaxpr_to_mlir_module_duration",
                         "/jax/core/compile/backend_compile_duration")
STAGE_OF_EVENT = {TRACE: "trace_s", LOWER: "lower_s", COMPILE: "compile_s"}


def count_equations(jaxpr) -> int:
    """Equations of `jaxpr` (a `Jaxpr` or `ClosedJaxpr`), each equation counting one plus the
    equations of every sub-jaxpr among its parameters (jit bodies, while cond and body, cond
    branches, scan, shard_map, custom_jvp/vjp bodies), recursively, at each use: the size of the
    program once its calls are inlined."""
    total = 0
    for eqn in getattr(jaxpr, "jaxpr", jaxpr).eqns:
        total += 1
        for value in eqn.params.values():
            for item in value if isinstance(value, (tuple, list)) else (value,):
                if isinstance(item, (jcore.Jaxpr, jcore.ClosedJaxpr)):
                    total += count_equations(item)
    return total


FRIENDLY = {
    "pendjax.region.prepare.prepare_one": "prepare",
    "pendjax.critical.critical_steering_one": "delta_c",
    "pendjax.region.engine._summarise": "summary",
}


def program_label(name: str, args, kwargs) -> str:
    """The table's name of a call of the program `name` (the issue's names for its programs)."""
    if name == "pendjax.region.queue.chunk":
        from pendjax.region.queue import PointSource, integration_dtype

        source = "" if isinstance(args[3], PointSource) else f" ({type(args[3]).__name__})"
        return f"queue {jax.numpy.dtype(integration_dtype(args[6])).name}{source}"
    if name == "pendjax.region.refine._level":
        return f"refine level s={kwargs['s']} cap={kwargs['cap']}"
    return FRIENDLY.get(name, name.removeprefix("pendjax."))


class Recorder:
    """The rows of every program compiled while `tire` is set (see the module docstring)."""

    def __init__(self):
        self.rows: list[dict] = []
        self.tire: str | None = None
        self.other: dict[str, dict] = {}
        self.compiled_again: collections.Counter = collections.Counter()
        """Trace, lowering and compile seconds during a measured program's own call, by program
        name (none expected: the call finds what its stages made)."""
        self._stage: str | None = None    # the ahead-of-time stage running, None outside them
        self._calling: str | None = None  # the name of the measured program being called
        self._events = 0
        jax.monitoring.register_event_duration_secs_listener(self._event)

    def close(self) -> None:
        """Stop listening to JAX's compile events."""
        jax.monitoring.unregister_event_duration_listener(self._event)

    def _event(self, event, duration, **kwargs):
        if event not in STAGE_OF_EVENT or self.tire is None:
            return
        self._events += 1
        if self._stage is not None:
            return  # inside a measured program's stages: their wall-clock times hold it
        if self._calling is not None:
            self.compiled_again[self._calling] += duration
            return
        row = self.other.setdefault(self.tire, dict(program="other", tire=self.tire, equations=None,
                                                    trace_s=0.0, lower_s=0.0, compile_s=0.0,
                                                    programs=0))
        row[STAGE_OF_EVENT[event]] += duration
        row["programs"] += event == COMPILE

    def wrap(self, jitted, name: str) -> _Measured:
        """`jitted` (a `jax.jit` function) measured under the program name `name`."""
        return _Measured(self, jitted, name)

    def call(self, jitted, name: str, args, kwargs):
        """`jitted(*args, **kwargs)`, measured first unless it runs under a trace (or while no
        tire is set, or inside another program's stages)."""
        leaves = jax.tree.leaves((args, kwargs))
        if self.tire is None or self._stage is not None or any(
                isinstance(leaf, jax.core.Tracer) for leaf in leaves):
            return jitted(*args, **kwargs)
        self.measure(jitted, name, args, kwargs)
        self._calling = name
        try:
            return jitted(*args, **kwargs)
        finally:
            self._calling = None

    def measure(self, jitted, name, args, kwargs) -> None:
        """Trace, lower and compile one call; a row where anything was new."""
        self._events = 0
        try:
            self._stage = "trace"
            t0 = time.perf_counter()
            traced = jitted.trace(*args, **kwargs)
            self._stage = "lower"
            t1 = time.perf_counter()
            lowered = traced.lower()
            self._stage = "compile"
            t2 = time.perf_counter()
            lowered.compile()
            t3 = time.perf_counter()
        finally:
            self._stage = None
        if self._events == 0:
            return
        label = program_label(name, args, kwargs)
        same = sum(r["tire"] == self.tire and r["program"].split(" #")[0] == label for r in self.rows)
        row = dict(program=label if same == 0 else f"{label} #{same + 1}", tire=self.tire,
                   equations=count_equations(traced.jaxpr), trace_s=t1 - t0, lower_s=t2 - t1,
                   compile_s=t3 - t2)
        self.rows.append(row)

    def install(self) -> int:
        """Wrap every `jax.jit` function of the loaded pendjax modules; returns how many."""
        from pendjax._batch import Batched
        from pendjax.tracestore import StoredProgram

        jit_type = type(jax.jit(lambda x: x))
        wrapped = {}
        for module in [m for n, m in sys.modules.items() if n == "pendjax" or n.startswith("pendjax.")]:
            for attr, value in list(vars(module).items()):
                program = value.program if isinstance(value, Batched) else value
                if isinstance(program, StoredProgram):
                    if id(program) not in wrapped:
                        wrapped[id(program)] = program
                        program.jitted = self.wrap(program.jitted, program.name)
                elif type(value) is jit_type:
                    if id(value) not in wrapped:
                        wrapped[id(value)] = self.wrap(value, f"{value.__module__}.{value.__qualname__}")
                    setattr(module, attr, wrapped[id(value)])
        return len(wrapped)

    def results(self) -> list[dict]:
        """Every row, each tire's "other" row after its programs, with `share` of the tire's
        compile seconds."""
        out = []
        for tire in dict.fromkeys(r["tire"] for r in self.rows):
            rows = [r for r in self.rows if r["tire"] == tire] + (
                [self.other[tire]] if tire in self.other else [])
            total = sum(r["compile_s"] for r in rows)
            out += [dict(r, share=r["compile_s"] / total if total else float("nan")) for r in rows]
        return out


class _Measured:
    """A `jax.jit` function whose calls go through `Recorder.call` (attributes: the function's)."""

    def __init__(self, recorder: Recorder, jitted, name: str):
        self._recorder, self._jitted, self._name = recorder, jitted, name

    def __call__(self, *args, **kwargs):
        return self._recorder.call(self._jitted, self._name, args, kwargs)

    def __getattr__(self, attr):
        return getattr(self._jitted, attr)


def tire_model(tire: str):
    """The model of a tire name of `TIRES`."""
    import pendjax as pj

    if tire == "hybrid":
        return pj.presets.ford_explorer_paper()
    vehicle_a = pj.Vehicle(m=2000.0, Iz=3500.0, lf=1.3, lr=1.5, h=0.6)
    if tire == "magic":
        mf = pj.tires.MagicFormula(B=10.0, C=1.9, E=0.97, mu=1.0)
    else:
        mf = pj.tires.MagicFormula.from_tir(TIR)
    return pj.RearSlipModel(vehicle=vehicle_a, front=mf, rear=mf)


def measure_tire(recorder: Recorder, spec, tire: str) -> None:
    """One region chunk and one δ_c chunk of `spec` for `tire`, measured by `recorder`."""
    from pendjax.atlas import build

    tasks = build.chunk_tasks(spec)
    model = tire_model(tire)
    jax.clear_caches()
    recorder.tire = tire
    try:
        for job, run in (("region", build._region_arrays), ("critical", build._critical_arrays)):
            task = next((t for t in tasks if t.job == job), None)
            if task is not None:
                run(spec, model, build._conditions(spec, task)[0])
    finally:
        recorder.tire = None


def cold_atlas(spec_path: pathlib.Path) -> dict:
    """Wall seconds of `pendjax atlas build spec_path` in a fresh process, caches empty."""
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR",)}
    with tempfile.TemporaryDirectory(prefix="bench_compile_") as tmp:
        env["PENDJAX_CACHE_DIR"] = str(pathlib.Path(tmp) / "cache")
        cmd = [sys.executable, "-c", "import sys; from pendjax.cli import main; sys.exit(main())",
               "atlas", "build", str(spec_path), "-o", str(pathlib.Path(tmp) / "atlas.h5"), "-q"]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        seconds = time.perf_counter() - t0
    if done.returncode:
        sys.exit(f"bench_compile: the atlas build failed (exit {done.returncode}):\n"
                 f"{done.stdout}{done.stderr}")
    return dict(spec=str(spec_path), seconds=seconds, output=done.stdout.strip().splitlines()[-1:])


def fmt(value, spec: str, width: int) -> str:
    return f"{'—':>{width}}" if value is None else format(value, spec)


def print_table(rows: list[dict]) -> None:
    width = max(len("program"), *(len(r["program"]) for r in rows))
    print(f"{'program':<{width}}  {'tire':<6}  {'equations':>9}  {'trace s':>8}  {'lower s':>8}  "
          f"{'compile s':>9}  {'share':>6}")
    for r in rows:
        print(f"{r['program']:<{width}}  {r['tire']:<6}  {fmt(r['equations'], '9d', 9)}  "
              f"{r['trace_s']:8.2f}  {r['lower_s']:8.2f}  {r['compile_s']:9.2f}  {r['share']:6.1%}"
              + (f"  ({r['programs']} programs)" if "programs" in r else ""))
    by_tire = collections.defaultdict(list)
    for r in rows:
        by_tire[r["tire"]].append(r)
    for tire, rs in by_tire.items():
        sums = {k: sum(r[k] for r in rs) for k in ("trace_s", "lower_s", "compile_s")}
        prepare = next((r for r in rs if r["program"] == "prepare"), None)
        ratio = (f"; prepare {prepare['equations']} equations = "
                 f"{prepare['equations'] / PREPARE_TARGET:.2f}× the target {PREPARE_TARGET}" if prepare else "")
        print(f"{tire}: total trace {sums['trace_s']:.1f} s, lower {sums['lower_s']:.1f} s, "
              f"compile {sums['compile_s']:.1f} s over {len(rs)} rows{ratio}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tires", nargs="+", choices=TIRES, default=list(TIRES),
                    help="tires to measure (default: all three)")
    ap.add_argument("--spec", type=pathlib.Path, default=ROOT / "atlas" / "paper.toml",
                    help="atlas spec whose grid, options and chunks are measured (default atlas/paper.toml)")
    ap.add_argument("--atlas", action="store_true",
                    help="also time the cold `pendjax atlas build SPEC` in a fresh process (a minute or more)")
    ap.add_argument("--json", type=pathlib.Path, help="write the rows to this file (JSON)")
    args = ap.parse_args()

    load_start = os.getloadavg()
    os.environ["PENDJAX_CACHE_DIR"] = "off"  # before pendjax is imported
    jax.config.update("jax_enable_compilation_cache", False)
    import pendjax.atlas.build  # noqa: F401  (every module whose programs a build runs, loaded
    import pendjax.critical  # noqa: F401  before `Recorder.install` wraps them)
    import pendjax.region  # noqa: F401
    from pendjax.atlas import load_spec
    from pendjax.cache import use_host_cores

    devices = use_host_cores()  # as `pendjax atlas build`: one CPU device per core
    spec = load_spec(args.spec)
    if spec.numerics.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    recorder = Recorder()
    n_wrapped = recorder.install()
    print(f"load average at start {load_start[0]:.2f} {load_start[1]:.2f} {load_start[2]:.2f}; "
          f"{devices} devices, {n_wrapped} jit programs wrapped, spec {args.spec}")
    for tire in args.tires:
        t0 = time.perf_counter()
        measure_tire(recorder, spec, tire)
        print(f"{tire}: {time.perf_counter() - t0:.1f} s for one region chunk and one δ_c chunk", flush=True)
    recorder.close()
    rows = recorder.results()
    print_table(rows)
    for name, seconds in recorder.compiled_again.items():
        print(f"warning: {name} traced, lowered or compiled again at its call: {seconds:.2f} s "
              "not in the table")
    atlas = cold_atlas(args.spec) if args.atlas else None
    if atlas:
        print(f"cold atlas ({args.spec}, fresh process, empty cache): {atlas['seconds']:.1f} s "
              f"{' '.join(atlas['output'])}")
    load_end = os.getloadavg()
    print(f"load average at end {load_end[0]:.2f} {load_end[1]:.2f} {load_end[2]:.2f}")
    if args.json:
        args.json.write_text(json.dumps(dict(
            rows=rows, atlas=atlas, load_start=load_start, load_end=load_end, devices=devices,
            cpu_count=os.cpu_count(), jax=jax.__version__, prepare_target=PREPARE_TARGET,
            date=time.strftime("%Y-%m-%d %H:%M:%S %Z")), indent=1))


if __name__ == "__main__":
    main()
