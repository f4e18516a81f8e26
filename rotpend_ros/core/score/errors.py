"""The benchmark's one error: an unknown rig, controller or condition, named with the choices."""
from __future__ import annotations

import difflib
from typing import Iterable


class ScoreError(ValueError):
    """An unknown rig, controller or condition; the message names it and the choices."""


def unknown(kind: str, name: str, choices: Iterable[str]) -> ScoreError:
    """The error for an unknown ``name`` of ``kind``: the closest choice first, then all."""
    choices = list(choices)
    close = difflib.get_close_matches(name, choices, n=1, cutoff=0.4)
    hint = f' (closest: {close[0]!r})' if close else ''
    return ScoreError(f'unknown {kind} {name!r}{hint}; choose from ' + ', '.join(choices))
