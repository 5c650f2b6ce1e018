"""Switches read from the environment: one parser for every `PENDJAX_*` on/off variable.

`flag(name, default)` reads `name` as a boolean in the usual spellings, case and surrounding
spaces aside: true/yes/on/1 and false/no/off/0 (also none, and the empty string, for off); any
other value raises ValueError naming the variable and the value. Standard library only.
"""

from __future__ import annotations

import os

TRUE = ("1", "true", "yes", "on")
FALSE = ("", "0", "false", "no", "off", "none")


def flag(name: str, default: bool) -> bool:
    """The switch `name` of the environment (`default` where it is not set)."""
    raw = os.environ.get(name)
    if raw is None:
        return default
    text = raw.strip().lower()
    if text in TRUE:
        return True
    if text in FALSE:
        return False
    raise ValueError(f"environment variable {name}={raw!r} is not a switch: use one of "
                     f"{', '.join(TRUE)} (on) or {', '.join(v for v in FALSE if v)} (off)")
