"""What every command shares: the one error format, task-name suggestions, number types for flags.

Errors print one line, ``sketchrl <command>: error: <message>``, and return
exit status 2; paths inside the installed package are shown relative to it
(``sketchrl/worlds/craft/craft.toml``), never as absolute paths.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from collections.abc import Sequence
from pathlib import Path

from sketchrl.training.config import finite_float

__all__ = ["check_task_names", "clean", "fail", "finite_float", "non_negative_float", "positive_float",
           "positive_int", "suggest", "world_task_names"]

_PACKAGE = Path(__file__).resolve().parent.parent


def clean(message: str) -> str:
    """``message`` with absolute paths of the package's own files shown as ``sketchrl/...``."""
    return str(message).replace(str(_PACKAGE) + "/", "sketchrl/").replace(str(_PACKAGE), "sketchrl")


def fail(command: str, message: object) -> int:
    """Print ``sketchrl <command>: error: <message>`` (one line) to stderr; returns 2."""
    text = " ".join(clean(str(message)).split("\n"))
    print(f"sketchrl {command}: error: {text}", file=sys.stderr)
    return 2


def suggest(name: str, known: Sequence[str]) -> str:
    """`` did you mean 'x'?`` for the closest of ``known`` (case-insensitive), else ''."""
    lower = {k.lower(): k for k in known}
    close = difflib.get_close_matches(name.lower(), list(lower), n=1, cutoff=0.6)
    return f"; did you mean {lower[close[0]]!r}?" if close else ""


def check_task_names(names: Sequence[str] | None, known: Sequence[str], world: str) -> None:
    """ValueError for the first name not in ``known``: a suggestion, then the known tasks."""
    for name in names or ():
        if name not in known:
            raise ValueError(f"unknown task {name!r} for world {world!r}{suggest(name, known)} "
                             f"(known tasks: {', '.join(repr(t) for t in known)})")


def world_task_names(world: str, world_file: str | None = None) -> list[str]:
    """The task names of a world (its registry entry or ``world_file``), read without torch or numba."""
    from sketchrl.spec import load_world_spec
    from sketchrl.worlds.registry import world_entry

    return list(load_world_spec(world_entry(world).resolve_world_file(world_file), expected_name=world).task_names)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value
