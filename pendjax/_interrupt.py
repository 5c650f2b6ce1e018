"""SIGTERM as Ctrl-C for `pendjax atlas build`: `stop_as_ctrl_c`, its handler of both, raises
`KeyboardInterrupt`, so the build stops (the chunks written are kept, one line, exit 130).

Python ignores an exception raised inside a garbage-collector callback (it prints "Exception
ignored in ...") and JAX registers one (`_xla_gc_callback`): a signal that landed there was
lost and the build ran on to the end, exit 0. There the handler raises nothing and sends the
signal again `RESEND_S` later, when the callback has returned.
"""

from __future__ import annotations

import gc
import os
import threading

RESEND_S = 0.1
"""Seconds after which a signal that landed inside a garbage-collector callback is sent again."""


def stop_as_ctrl_c(signum, frame) -> None:
    """A signal handler: raise `KeyboardInterrupt`, unless `frame` runs inside a callback of
    `gc.callbacks` (then send `signum` to this process again in `RESEND_S`)."""
    callbacks = {getattr(cb, "__code__", None) for cb in gc.callbacks}
    while frame is not None:
        if frame.f_code in callbacks:
            threading.Timer(RESEND_S, os.kill, (os.getpid(), signum)).start()
            return
        frame = frame.f_back
    raise KeyboardInterrupt
