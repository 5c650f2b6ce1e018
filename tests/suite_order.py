"""The suite's order under `--dist loadfile`: the heaviest work units first, so the two workers
finish together instead of one running a large file alone at the end (longest first: each unit
goes to the worker that falls idle, the short ones fill in last)."""

GROUPS = {
    "tests/test_atlas_build.py": "tiny atlas", "tests/test_explore.py": "tiny atlas",
    "tests/test_export_c.py": "tiny atlas",
    "tests/test_explore_hostile.py": "tir atlas", "tests/test_atlas_spec.py": "tir atlas",
    "tests/test_faults.py": "16-point builds", "tests/test_adaptive.py": "16-point builds",
}
"""Test files that run as one unit, on one worker, as they build atlases of the same programs in
this process: "tiny atlas" shares one (the `tiny_build` fixture of tests/conftest.py: built
once), "tir atlas" builds `helpers.tir_car_spec` twice, compiled once; "16-point builds" build
atlas/tiny.toml's car on a 16 × 16 grid in chunks of one condition (`helpers.FAULT`, and
test_adaptive's `ADAPTIVE`), compiled once, and their subprocesses' builds load it from the
shared cache the first wrote."""

HEAVY_FIRST = (
    "tiny atlas",
    "tests/test_notebooks.py::test_notebook_runs_at_reduced_size[02_phase_portraits]",
    "tests/test_limit_cycle.py", "tests/test_region.py", "tir atlas",
    "16-point builds", "tests/test_sensitivity.py", "tests/test_refine.py",
    "tests/test_notebooks.py::test_notebook_runs_at_reduced_size[04_sensitivity]",
    "tests/test_notebooks.py::test_notebook_runs_at_reduced_size[05_pendulum_turn]",
    "tests/test_notebooks.py::test_notebook_runs_at_reduced_size[03_stability_surfaces]",
    "tests/test_cli_errors.py", "tests/test_docs.py",
    "tests/test_build_processes.py", "tests/test_cache.py",
)
"""Work units that took over 40 s of a worker in CI (2026-12-25), heaviest first: a group, a
test file, or one notebook run (a unit of its own: it runs in its own kernel and shares no
fixture with the file's other tests)."""


def heavy_first(config, log):
    """xdist's `loadfile` scheduler that joins the GROUPS' files, splits out the HEAVY_FIRST
    tests and hands out the first HEAVY_FIRST unit still waiting before any other (the rest in
    xdist's order)."""
    from xdist.scheduler import LoadFileScheduling

    rank = {unit: i for i, unit in enumerate(HEAVY_FIRST)}

    class HeavyFirst(LoadFileScheduling):
        def _split_scope(self, nodeid):
            if nodeid in rank:
                return nodeid
            path = super()._split_scope(nodeid)
            return GROUPS.get(path, path)

        def _assign_work_unit(self, node):
            first = min(self.workqueue, key=lambda unit: rank.get(unit, len(rank)))
            self.workqueue.move_to_end(first, last=False)
            super()._assign_work_unit(node)

    return HeavyFirst(config, log)
