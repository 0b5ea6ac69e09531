"""The hint an error about a mistyped name gives: the closest name that exists."""
from __future__ import annotations

import difflib
from typing import Iterable


def did_you_mean(name: object, known: Iterable[str], prefix: str = "") -> str:
    """`` (did you mean 'x'?)`` with the known name closest to ``name`` (``prefix`` put
    before it, e.g. a config section), or '' when none is close."""
    close = difflib.get_close_matches(str(name), sorted(known), n=1)
    return f" (did you mean {prefix + close[0]!r}?)" if close else ""
