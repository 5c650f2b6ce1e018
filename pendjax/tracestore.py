"""Traced programs kept on disk (`jax.export`), so a warm process does not trace them again.

JAX's persistent compilation cache (`pendjax.cache`) skips XLA's compilation, but every process
still traces the Python of each program and lowers it to StableHLO before it can look the
compiled program up: for the default atlas that is about a third of a warm build. A
`StoredProgram` is a `jax.jit` function that, once a store is enabled (`enable`, done by
`pendjax.cache.enable_compilation_cache`), exports its program the first time it meets a new
call signature and, in later processes, calls the stored module instead of tracing.

A stored program is found only under a key that holds everything its trace depends on: the
program's name, the SHA-256 of pendjax's source files, the JAX, jaxlib and equinox versions,
JAX's trace-affecting configuration, the backend and its devices, and the call's pytree structure
(with every static field) and its leaves' shapes, dtypes and weak types. Calls under a
transformation (`grad`, `vmap`, an outer `jit`) and calls while no store is enabled are plain
`jax.jit` calls. Files are written whole to a temporary name and renamed, so a reader never
sees a partial one; one that cannot be read is ignored and replaced.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import pathlib
import pickle
import threading
import weakref

import jax
import numpy as np
from jax.sharding import PartitionSpec as P

_store: pathlib.Path | None = None
_programs: weakref.WeakSet = weakref.WeakSet()  # every StoredProgram, for `enable`
_log = logging.getLogger(__name__)

SUFFIX = ".jaxexport"
"""The file suffix of a stored program."""


def enable(path) -> pathlib.Path:
    """Keep traced programs in the directory `path` (created if missing). Enabling the store
    that is enabled already changes nothing: programs loaded from it stay loaded (a Dask worker
    enables it before every chunk). Another store, or one enabled after `disable`, is read
    afresh. Returns the directory."""
    global _store
    path = pathlib.Path(path)
    path.mkdir(parents=True, exist_ok=True)
    if _store is not None and _store.resolve() == path.resolve():
        return _store
    _store = path
    for program in list(_programs):
        program._calls.clear()
    return path


def disable() -> None:
    """Stop reading and writing stored programs (calls trace as plain `jax.jit`)."""
    global _store
    _store = None


@functools.cache
def source_hash() -> str:
    """SHA-256 over pendjax's Python source files (names and bytes)."""
    root = pathlib.Path(__file__).parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _context() -> tuple:
    """JAX's trace-affecting configuration (what `jax.jit` keys its own traces by)."""
    from jax._src import config

    # its axis environment prints with its address; outside transformations it is empty
    return tuple(type(v).__name__ if _ADDRESS in repr(v) else v for v in config.trace_context())


def _environment(context: tuple) -> str:
    import equinox
    import jaxlib

    devices = [(d.platform, d.device_kind) for d in jax.local_devices()]
    return repr((source_hash(), jax.__version__, jaxlib.__version__, equinox.__version__, context,
                 jax.default_backend(), devices))


_ADDRESS = " at 0x"
"""How the repr of an object without a value repr starts its address: a key holding one would
differ in every process."""


def _aval(leaf):
    aval = jax.api_util.shaped_abstractify(leaf)
    return aval.shape, str(aval.dtype), aval.weak_type


def _caller(exported):
    """`exported.call` under `jax.jit`; a program over several devices (the work queue's
    `shard_map`) gets its inputs replicated over the same number of local devices, as the traced
    program received them."""
    if exported.nr_devices == 1:
        return jax.jit(exported.call)
    mesh = jax.sharding.Mesh(jax.local_devices()[: exported.nr_devices], ("devices",))
    return jax.jit(exported.call, in_shardings=jax.sharding.NamedSharding(mesh, P()))


def _uncommitted(leaf):
    """`leaf` as `jax.jit` would return it from uncommitted inputs. A stored program's outputs
    are committed to their device; beside several local devices that would refuse them to a
    program on all of them (the work queue), so they are copied through the host (no public API
    drops the commitment)."""
    if len(leaf.sharding.device_set) > 1:
        return leaf
    return jax.numpy.asarray(np.asarray(leaf))


class StoredProgram:
    """`jax.jit(fun)` whose traced program is stored on disk under `name` (see the module).

    `fun` takes pytrees of arrays positionally and static values (hashable, with a repr that
    shows their value) by the keywords `static_argnames`; it returns a pytree of arrays. Its
    behaviour must follow from its source and its arguments (no closure over changing state).
    """

    def __init__(self, fun, name: str, static_argnames: tuple[str, ...] = ()):
        self.fun = fun
        self.name = name
        self.static_argnames = tuple(static_argnames)
        self.jitted = jax.jit(fun, static_argnames=static_argnames)
        self._calls = {}  # (context, tree, avals, static) → (callable on leaves, output tree);
        # emptied when `enable` switches stores, so it always refers to the enabled one
        _programs.add(self)

    def __call__(self, *args, **static):
        if not set(static) <= set(self.static_argnames):
            raise TypeError(f"{self.name}: keyword arguments must be static "
                            f"({', '.join(self.static_argnames) or 'none'}), got {sorted(static)}")
        if _store is None:
            return self.jitted(*args, **static)
        leaves, tree = jax.tree_util.tree_flatten(args)
        if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
            return self.jitted(*args, **static)
        avals = tuple(_aval(leaf) for leaf in leaves)
        static = tuple(sorted(static.items()))
        key = (_context(), tree, avals, static)
        entry = self._calls.get(key)
        if entry is None:
            entry = self._calls[key] = self._load(tree, avals, static, key[0])
        if entry is False:  # this call's program is not stored
            return self.jitted(*args, **dict(static))
        call, out_tree = entry
        out = call(*leaves)
        if jax.local_device_count() > 1:
            out = [_uncommitted(leaf) for leaf in out]
        return jax.tree_util.tree_unflatten(out_tree, out)

    def path(self, tree, avals, static=(), context=None) -> pathlib.Path | None:
        """The file of the program for a call of structure `tree`, leaves `avals` and static
        arguments `static` ((name, value) pairs) under JAX's configuration `context` (default:
        the current one); None where the call's key would not be the same in another process
        (a static value that prints with its address)."""
        context = _context() if context is None else context
        text = repr((self.name, _environment(context), str(tree), avals, static))
        if _ADDRESS in text:
            _log.debug("%s: not stored, its key holds an address: %s", self.name, text)
            return None
        key = hashlib.sha256(text.encode()).hexdigest()
        return _store / f"{self.name}-{key[:40]}{SUFFIX}"

    def _load(self, tree, avals, static, context):
        path = self.path(tree, avals, static, context)
        if path is None:
            return False
        try:
            stored = pickle.loads(path.read_bytes())
            exported = jax.export.deserialize(stored["exported"])
            out_tree = jax.tree_util.tree_structure(stored["skeleton"])
        except Exception:  # missing, partial or from another layout: export afresh
            exported, out_tree = self._export(tree, avals, static, path)
            if exported is None:
                return False
        return _caller(exported), out_tree

    def _export(self, tree, avals, static, path):
        out_trees = []

        def flat(*flat_leaves):
            out = self.fun(*jax.tree_util.tree_unflatten(tree, flat_leaves), **dict(static))
            out_leaves, out_tree = jax.tree_util.tree_flatten(out)
            out_trees.append(out_tree)
            return out_leaves

        specs = [jax.ShapeDtypeStruct(shape, dtype, weak_type=weak) for shape, dtype, weak in avals]
        try:
            exported = jax.export.export(jax.jit(flat))(*specs)
        except Exception as err:  # a program export does not support: trace as plain jit
            _log.debug("%s: not stored, export failed: %s", self.name, err)
            return None, None
        out_tree = out_trees[-1]
        if exported.nr_devices > 1 and any(s is not None and not s.is_replicated()
                                           for s in exported.in_shardings_hlo):
            _log.debug("%s: not stored, its inputs are sharded", self.name)
            return None, None
        skeleton = jax.tree_util.tree_unflatten(out_tree, [0] * out_tree.num_leaves)
        try:
            data = pickle.dumps({"exported": bytes(exported.serialize()), "skeleton": skeleton})
            if str(jax.tree_util.tree_structure(pickle.loads(data)["skeleton"])) != str(out_tree):
                raise ValueError(f"the output structure {out_tree} does not survive pickling")
        except Exception as err:
            _log.debug("%s: not stored: %s", self.name, err)
            return exported, out_tree
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
        try:
            tmp.write_bytes(data)
            tmp.replace(path)
        except OSError:
            tmp.unlink(missing_ok=True)
        return exported, out_tree


def stored(static_argnames: tuple[str, ...] = ()):
    """Decorator: `StoredProgram(fun, "<module>.<qualname>", static_argnames)`."""
    def wrap(fun):
        return StoredProgram(fun, f"{fun.__module__}.{fun.__qualname__}", static_argnames)

    return wrap
