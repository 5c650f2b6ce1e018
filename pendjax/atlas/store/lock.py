"""The one-writer rule of an output: `OutputLock`, an exclusive lock on `<out>.lock` taken with
`filelock` (an OS lock on every platform: `flock` on POSIX, `LockFileEx` on Windows), and the
lock a writer of a `.part` file uses (`writer_lock`). Only writers import this module.
"""

from __future__ import annotations

import contextlib
import os
import pathlib

import filelock

from ..errors import AtlasError
from . import points
from .files import LOCK_SUFFIX, Closing, final_path


class OutputLock(Closing):
    """The exclusive lock of an output path `out`: an OS lock on `<out>.lock`, which one open file
    of one process holds at a time (the OS releases it when the process dies, however it dies).

    `build_atlas` takes it before it creates, truncates or deletes anything and holds it until
    the final rename is done, so a second build of the same output (or an `--overwrite` of it)
    is refused while the first runs. An `AtlasWriter` of `<out>.part` uses the lock this
    process holds, or takes its own. Releasing the lock removes the lock file (while still
    holding it; a process that locks the file in that instant finds it unlinked and is refused,
    as if its holder still ran); one left by a killed process is an empty, unlocked file and is
    reused.

    Raises `AtlasError` when another process (or another `OutputLock` of this one) holds the lock,
    or the lock file cannot be created.
    """

    _held: dict[str, OutputLock] = {}

    def __init__(self, out):
        self.out = pathlib.Path(out)
        self.path = self.out.with_name(self.out.name + LOCK_SUFFIX)
        self._lock = _acquire(self.path, self.out)
        self.writer = None
        """The open `AtlasWriter` of this output (one at a time), set by the writer."""
        OutputLock._held[os.path.abspath(self.path)] = self
        points.passed("locked")

    @classmethod
    def held(cls, out) -> OutputLock | None:
        """The lock of `out` if this process holds it."""
        out = pathlib.Path(out)
        return cls._held.get(os.path.abspath(out.with_name(out.name + LOCK_SUFFIX)))

    def close(self) -> None:
        if self._lock is None:
            return
        OutputLock._held.pop(os.path.abspath(self.path), None)
        with contextlib.suppress(OSError):  # Windows: the lock's own release removes the file
            self.path.unlink(missing_ok=True)
        self._lock.release()
        self._lock = None


def _acquire(path: pathlib.Path, out: pathlib.Path) -> filelock.BaseFileLock:
    """The lock file `path` (created if missing) held exclusively, without waiting (a file its
    holder unlinked as it released it does not count: `filelock` checks the link)."""
    if not path.parent.is_dir():  # filelock would create the folder
        raise AtlasError(f"{out}: cannot create the lock file {path}: the folder {path.parent} "
                         "does not exist")
    lock = filelock.FileLock(path, timeout=0, thread_local=False)
    try:
        lock.acquire()
    except filelock.Timeout:
        raise AtlasError(f"{out}: another build is writing it (it holds the lock {path}); "
                         "wait for it to finish, or stop it, and try again") from None
    except OSError as err:
        raise AtlasError(f"{out}: cannot create the lock file {path}: "
                         f"{err.strerror or err}") from None
    return lock


def writer_lock(part: pathlib.Path) -> tuple[OutputLock, bool]:
    """(the lock of the output of `part`, whether the writer owns it): the one this process
    holds (a build's), or a new one. Raises `AtlasError` where a writer of this process has
    the file open, or another process holds the lock."""
    final = final_path(part)
    held = OutputLock.held(final)
    if held is None:
        return OutputLock(final), True
    if held.writer is not None:
        raise AtlasError(f"{part}: another build is writing this file (a writer of this process "
                         "has it open)")
    return held, False
