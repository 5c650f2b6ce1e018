"""Traced programs kept on disk (`jax.export`), so a warm process does not trace them again.

JAX's persistent compilation cache (`pendjax.cache`) skips XLA's compilation, but every process
still traces the Python of each program and lowers it to StableHLO before it can look the
compiled program up: for the default atlas that is about a third of a warm build. A
`StoredProgram` is a `jax.jit` function that, once a store is enabled (`enable`, done by
`pendjax.cache.enable_compilation_cache`), exports its program the first time it meets a new
call signature and, in later processes, calls the stored module instead of tracing.

A stored program is found only under a key that holds everything its trace depends on: the
program's name, the SHA-256 of pendjax's source files (and of the files a program declares as
its `sources`), the JAX, jaxlib, equinox and numpy versions, JAX's trace-affecting configuration,
the backend and its devices, and the call's pytree structure (with every static field) and its
leaves' shapes, dtypes and weak types. The key can vouch only for code whose source it hashes:
a call whose function, pytree node types or static values are defined outside pendjax (a user's
own tire or model class, say) and outside the program's declared `sources` is never stored
(one log line per program and class, at INFO level) and runs as plain `jax.jit`; JAX's own
compilation cache, keyed by the compiled program itself, still serves it. Calls under a
transformation (`grad`, `vmap`, an outer `jit`) and calls while no store is enabled are plain
`jax.jit` calls, as are all calls under a JAX without the internal the key reads (JAX's trace
configuration, `pendjax._jaxinternals.trace_context`: one warning line says so).

A stored file is signed (HMAC-SHA256 over its key and contents) with a random key kept private
to the user (`key_path()`, mode 0600), and its contents are unpickled only once the signature
checks: a file planted in a shared cache directory, or one renamed to another call's name, is
never loaded, only replaced. Files are written whole to a temporary name and renamed, so a
reader never sees a partial one; one that cannot be read or verified is ignored and replaced.
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import logging
import os
import pathlib
import pickle
import secrets
import sys
import threading
import weakref

import jax
import numpy as np
from jax import export as jax_export  # a submodule `import jax` alone loads only in newer JAX
from jax.sharding import PartitionSpec as P

from ._jaxinternals import trace_context
from ._validate import is_traced

_store: pathlib.Path | None = None
_signing_key: bytes | None = None  # the key of `key_path()`, read when a store is enabled
_programs: weakref.WeakSet = weakref.WeakSet()  # every StoredProgram, for `enable`
_log = logging.getLogger(__name__)

SUFFIX = ".jaxexport"
"""The file suffix of a stored program."""

MAGIC = b"pendjax-trace-store-2\n"
"""The first bytes of a stored file; its HMAC-SHA256 signature (32 bytes) follows, then the
pickled contents."""

TRUSTED_LIBRARIES = ("builtins", "jax", "jaxlib", "equinox", "numpy", "ml_dtypes")
"""Packages whose definitions a key may hold: their versions are part of it (ml_dtypes through
jaxlib, which pins it)."""


def key_path() -> pathlib.Path:
    """The signing key of stored programs: `$XDG_STATE_HOME/pendjax/trace-store.key`, by default
    `~/.local/state/pendjax/trace-store.key` (32 random bytes, created on first use, mode 0600).
    It lives outside the cache directory on purpose: who can write a shared cache cannot sign."""
    base = os.environ.get("XDG_STATE_HOME") or pathlib.Path.home() / ".local" / "state"
    return pathlib.Path(base) / "pendjax" / "trace-store.key"


def _read_key(path: pathlib.Path) -> bytes:
    """The key in `path`, created (whole, atomically) if missing; OSError or ValueError where it
    cannot be made or is readable by others."""
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    if not path.exists():
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(secrets.token_bytes(32))
        try:
            os.link(tmp, path)           # fails where another process made it first: theirs wins
        except FileExistsError:
            pass
        finally:
            tmp.unlink()
    info = path.stat()
    if hasattr(os, "getuid") and (info.st_uid != os.getuid() or info.st_mode & 0o077):
        raise ValueError(f"{path} must belong to you and be readable by you only (chmod 600)")
    key = path.read_bytes()
    if len(key) != 32:
        raise ValueError(f"{path} holds {len(key)} bytes, not a 32-byte key (delete it)")
    return key


def enable(path) -> pathlib.Path | None:
    """Keep traced programs in the directory `path` (created if missing). Enabling the store
    that is enabled already changes nothing: programs loaded from it stay loaded (a Dask worker
    enables it before every chunk). Another store, or one enabled after `disable`, is read
    afresh. Returns the directory, or None (with a warning, and the store left disabled) where
    the signing key of `key_path()` cannot be read or made."""
    global _store, _signing_key
    path = pathlib.Path(path)
    path.mkdir(parents=True, exist_ok=True)
    if _store is not None and _store.resolve() == path.resolve():
        return _store
    try:
        _signing_key = _read_key(key_path())
    except (OSError, ValueError) as err:
        _log.warning("pendjax: traced programs are not stored (%s)", err)
        disable()
        return None
    _store = path
    for program in list(_programs):
        program._calls.clear()
    return path


def disable() -> None:
    """Stop reading and writing stored programs (calls trace as plain `jax.jit`)."""
    global _store
    _store = None


def _sign(key_text: str, contents: bytes) -> bytes:
    return hmac.new(_signing_key, key_text.encode() + b"\0" + contents, "sha256").digest()


def seal(key_text: str, contents: bytes) -> bytes:
    """The file that stores `contents` under the key `key_text` (signed with the user's key)."""
    return MAGIC + _sign(key_text, contents) + contents


def unseal(key_text: str, data: bytes) -> bytes:
    """The contents of a stored file `data` written under `key_text`; ValueError where it was not
    signed with the user's key for that key (planted, tampered, torn or renamed)."""
    start = len(MAGIC) + 32
    if not data.startswith(MAGIC) or not hmac.compare_digest(data[len(MAGIC):start],
                                                             _sign(key_text, data[start:])):
        raise ValueError("not a stored program signed for this key")
    return data[start:]


def _module_of(obj) -> str:
    """The module that defines `obj`: a class's or function's own, else its type's."""
    if isinstance(obj, type) or callable(obj) and hasattr(obj, "__qualname__"):
        return getattr(obj, "__module__", None) or "?"
    return type(obj).__module__


def _objects(value):
    """`value` and, inside tuples, lists, sets and dicts, every object it holds."""
    if isinstance(value, (tuple, list, set, frozenset)):
        for v in value:
            yield from _objects(v)
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from _objects(k)
            yield from _objects(v)
    yield value


def _definitions(tree, static):
    """Every pytree node type of `tree`, and every object in its auxiliary data (static fields)
    and in the static arguments `static` ((name, value) pairs)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        data = node.node_data()
        if data is not None:
            yield data[0]
            yield from _objects(data[1])
        stack.extend(node.children())
    yield from _objects(static)


@functools.cache
def source_hash() -> str:
    """SHA-256 over pendjax's Python source files (names and bytes)."""
    root = pathlib.Path(__file__).parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _environment(context: tuple) -> str:
    import equinox
    import jaxlib

    devices = [(d.platform, d.device_kind) for d in jax.local_devices()]
    return repr((source_hash(), jax.__version__, jaxlib.__version__, equinox.__version__,
                 np.__version__, context, jax.default_backend(), devices))


_ADDRESS = " at 0x"
"""How the repr of an object without a value repr starts its address: a key holding one would
differ in every process."""


def _aval(leaf):
    aval = jax.typeof(leaf)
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
    `code` is the function whose definition the key must cover (default `fun`; a batch wrapper
    names its kernel). `sources`: files of Python source beyond pendjax's own that `fun` and its
    arguments' classes are defined in; their bytes join the key, and only what they or pendjax
    define (besides `TRUSTED_LIBRARIES`) is stored.
    """

    def __init__(self, fun, name: str, static_argnames: tuple[str, ...] = (), *, code=None,
                 sources: tuple = ()):
        self.fun = fun
        self.name = name
        self.static_argnames = tuple(static_argnames)
        self.jitted = jax.jit(fun, static_argnames=static_argnames)
        self.code = fun if code is None else code
        self.sources = tuple(pathlib.Path(path).resolve() for path in sources)
        self._sources_hash = hashlib.sha256(b"".join(
            bytes(path) + b"\0" + path.read_bytes() for path in self.sources)).hexdigest()
        self._calls = {}  # (context, tree, avals, static) → (callable on leaves, output tree);
        # emptied when `enable` switches stores, so it always refers to the enabled one
        self._refused = set()  # foreign definitions already logged
        _programs.add(self)

    def _covers(self, module: str) -> bool:
        """Whether the key vouches for definitions of `module`: pendjax's, a trusted library's,
        or one of `sources`."""
        root = module.partition(".")[0]
        if root == "pendjax" or root in TRUSTED_LIBRARIES:
            return True
        file = getattr(sys.modules.get(module), "__file__", None)
        return file is not None and pathlib.Path(file).resolve() in self.sources

    def foreign(self, tree, static=()) -> str | None:
        """The first definition of a call (its code, the pytree node types of structure `tree`,
        its static fields and arguments) that the key does not cover, as `module.name`; None
        where the key covers them all."""
        for obj in (self.code, *_definitions(tree, static)):
            module = _module_of(obj)
            if not self._covers(module):
                return f"{module}.{getattr(obj, '__qualname__', type(obj).__qualname__)}"
        return None

    def __call__(self, *args, **static):
        if not set(static) <= set(self.static_argnames):
            raise TypeError(f"{self.name}: keyword arguments must be static "
                            f"({', '.join(self.static_argnames) or 'none'}), got {sorted(static)}")
        if _store is None:
            return self.jitted(*args, **static)
        leaves, tree = jax.tree_util.tree_flatten(args)
        context = None if is_traced(leaves) else trace_context()
        if context is None:  # under a transformation, or this JAX lacks the internal (store off)
            return self.jitted(*args, **static)
        avals = tuple(_aval(leaf) for leaf in leaves)
        static = tuple(sorted(static.items()))
        key = (context, tree, avals, static)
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
        found = self._key(tree, avals, static, context)
        return None if found is None else found[0]

    def _key(self, tree, avals, static, context):
        """(path, key text) of a call (see `path`), or None where it is not stored: its key
        would hold an address, or a definition the key does not cover (`foreign`)."""
        context = trace_context() if context is None else context
        if context is None:
            return None
        foreign = self.foreign(tree, static)
        if foreign is not None:
            if foreign not in self._refused:
                self._refused.add(foreign)
                _log.info("%s: not stored: %s is defined outside pendjax, so a stored trace "
                          "could outlive an edit of its code (JAX's compilation cache still "
                          "applies)", self.name, foreign)
            return None
        text = repr((self.name, _environment(context), self._sources_hash, str(tree), avals,
                     static))
        if _ADDRESS in text:
            _log.debug("%s: not stored, its key holds an address: %s", self.name, text)
            return None
        key = hashlib.sha256(text.encode()).hexdigest()
        return _store / f"{self.name}-{key[:40]}{SUFFIX}", key

    def _load(self, tree, avals, static, context):
        found = self._key(tree, avals, static, context)
        if found is None:
            return False
        path, key = found
        try:
            stored = pickle.loads(unseal(key, path.read_bytes()))  # only once its signature checks
            exported = jax_export.deserialize(stored["exported"])
            out_tree = jax.tree_util.tree_structure(stored["skeleton"])
        except Exception:  # missing, partial, unsigned, renamed or from another layout: export afresh
            exported, out_tree = self._export(tree, avals, static, path, key)
            if exported is None:
                return False
        return _caller(exported), out_tree

    def _export(self, tree, avals, static, path, key):
        out_trees = []

        def flat(*flat_leaves):
            out = self.fun(*jax.tree_util.tree_unflatten(tree, flat_leaves), **dict(static))
            out_leaves, out_tree = jax.tree_util.tree_flatten(out)
            out_trees.append(out_tree)
            return out_leaves

        specs = [jax.ShapeDtypeStruct(shape, dtype, weak_type=weak) for shape, dtype, weak in avals]
        try:
            exported = jax_export.export(jax.jit(flat))(*specs)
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
            tmp.write_bytes(seal(key, data))
            tmp.replace(path)
        except OSError:
            tmp.unlink(missing_ok=True)
        return exported, out_tree


def stored(static_argnames: tuple[str, ...] = ()):
    """Decorator: `StoredProgram(fun, "<module>.<qualname>", static_argnames)`."""
    def wrap(fun):
        return StoredProgram(fun, f"{fun.__module__}.{fun.__qualname__}", static_argnames)

    return wrap
