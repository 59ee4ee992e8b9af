"""World files: tasks, sketches and world-specific tables, loaded and checked.

A world file is TOML. The part every world shares is::

    [world]
    name = "craft"              # must match the world module that reads it

    [[tasks]]
    name = "make plank"
    sketch = ["get wood", "use toolshed"]
    held_out = false            # optional, default false
    # any further keys are world-specific task parameters (e.g. goal = "plank")

The symbol vocabulary is the set of symbols the tasks use, in order of first
appearance, unless the file lists it explicitly under ``[world] symbols``; then
every sketch symbol must be one of them. Everything else in the file belongs to
the world and is checked by the world's own loader, which reports problems
through :class:`WorldFileError` so that every message names the file and key.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np


class WorldFileError(ValueError):
    """A world file is malformed; the message names the file and the key."""

    def __init__(self, path: Path | str, key: str, message: str):
        self.path = Path(path)
        self.key = key
        super().__init__(f"{self.path}: [{key}] {message}" if key else f"{self.path}: {message}")


class UnknownTaskError(KeyError):
    """A task name that the world file does not define."""

    def __str__(self) -> str:  # KeyError quotes its argument; show the sentence instead
        return str(self.args[0])


@dataclass(frozen=True)
class Task:
    """One task: its name, its sketch (subtask symbols) and world-specific parameters."""

    name: str
    sketch: tuple[str, ...]
    held_out: bool = False
    params: Mapping[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.sketch)


@dataclass(frozen=True)
class WorldSpec:
    """A parsed world file: the shared task/sketch part plus the raw world tables."""

    name: str
    path: Path
    symbols: tuple[str, ...]
    tasks: tuple[Task, ...]
    raw: Mapping[str, Any]

    @property
    def task_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.tasks)

    @property
    def max_sketch_length(self) -> int:
        return max(len(t) for t in self.tasks)

    def task_index(self, name: str) -> int:
        for i, task in enumerate(self.tasks):
            if task.name == name:
                return i
        raise UnknownTaskError(
            f"unknown task {name!r} for world {self.name!r} ({self.path}); "
            f"known tasks: {', '.join(repr(t) for t in self.task_names)}"
        )

    def task_indices(self, names: Sequence[str] | None) -> np.ndarray:
        """Indices of the named tasks (all tasks when ``names`` is None)."""
        if names is None:
            return np.arange(len(self.tasks), dtype=np.int32)
        return np.array([self.task_index(n) for n in names], dtype=np.int32)

    def symbol_index(self, symbol: str) -> int:
        try:
            return self.symbols.index(symbol)
        except ValueError:
            raise WorldFileError(self.path, "symbols", f"unknown symbol {symbol!r}") from None

    def sketch_table(self) -> tuple[np.ndarray, np.ndarray]:
        """``(table, lengths)``: table[task, k] is the k-th symbol index (-1 past the end)."""
        table = np.full((len(self.tasks), self.max_sketch_length), -1, dtype=np.int32)
        lengths = np.zeros(len(self.tasks), dtype=np.int32)
        for i, task in enumerate(self.tasks):
            lengths[i] = len(task)
            for k, symbol in enumerate(task.sketch):
                table[i, k] = self.symbols.index(symbol)
        return table, lengths


def builtin_world_path(name: str) -> Path:
    """Path of a world file shipped with the package: ``sketchrl/worlds/<name>/<name>.toml``."""
    path = Path(str(resources.files("sketchrl.worlds").joinpath(name, f"{name}.toml")))
    if not path.exists():
        raise FileNotFoundError(f"no built-in world file {name!r} (looked for {path})")
    return path


def read_toml(path: Path | str) -> dict[str, Any]:
    """Read a TOML file, turning syntax errors into a :class:`WorldFileError`."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise WorldFileError(path, "", "file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise WorldFileError(path, "", f"TOML syntax error: {e}") from None


def require(table: Mapping[str, Any], key: str, kind: type | tuple[type, ...], path: Path, where: str) -> Any:
    """``table[key]``, checked to exist and be of ``kind``; errors name ``where.key``."""
    full = f"{where}.{key}" if where else key
    if key not in table:
        raise WorldFileError(path, full, "missing")
    value = table[key]
    if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
        raise WorldFileError(path, full, f"expected {_kind_name(kind)}, got {value!r}")
    if not isinstance(value, kind):
        raise WorldFileError(path, full, f"expected {_kind_name(kind)}, got {value!r}")
    return value


def optional_choice(table: Mapping[str, Any], key: str, choices: Sequence[str], path: Path, where: str) -> str:
    """``table[key]`` if present (else ``choices[0]``, the default), checked to be one of ``choices``."""
    value = table.get(key, choices[0])
    if value not in choices:
        full = f"{where}.{key}" if where else key
        raise WorldFileError(path, full, f"expected one of {', '.join(choices)}, got {value!r}")
    return value


def _kind_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(k.__name__ for k in kinds)


def parse_world_spec(data: Mapping[str, Any], path: Path | str, expected_name: str | None = None) -> WorldSpec:
    """Check the shared part of a world file (``[world]`` and ``[[tasks]]``)."""
    path = Path(path)
    world = require(data, "world", dict, path, "")
    name = require(world, "name", str, path, "world")
    if expected_name is not None and name != expected_name:
        raise WorldFileError(path, "world.name", f"this is a {name!r} world file, expected {expected_name!r}")
    task_tables = require(data, "tasks", list, path, "")
    if not task_tables:
        raise WorldFileError(path, "tasks", "no tasks defined")

    declared = world.get("symbols")
    if declared is not None:
        if not isinstance(declared, list) or not all(isinstance(s, str) for s in declared):
            raise WorldFileError(path, "world.symbols", f"expected a list of strings, got {declared!r}")
        if len(set(declared)) != len(declared):
            raise WorldFileError(path, "world.symbols", "duplicate symbols")
    symbols: list[str] = list(declared) if declared is not None else []

    tasks: list[Task] = []
    seen: set[str] = set()
    for i, table in enumerate(task_tables):
        where = f"tasks[{i}]"
        if not isinstance(table, dict):
            raise WorldFileError(path, where, f"expected a table, got {table!r}")
        task_name = require(table, "name", str, path, where)
        where = f"tasks[{i}] ({task_name!r})"
        if task_name in seen:
            raise WorldFileError(path, where, f"duplicate task name {task_name!r}")
        seen.add(task_name)
        sketch = require(table, "sketch", list, path, where)
        if not sketch:
            raise WorldFileError(path, f"{where}.sketch", "empty sketch")
        for symbol in sketch:
            if not isinstance(symbol, str):
                raise WorldFileError(path, f"{where}.sketch", f"symbols are strings, got {symbol!r}")
            if symbol not in symbols:
                if declared is not None:
                    raise WorldFileError(
                        path,
                        f"{where}.sketch",
                        f"symbol {symbol!r} is not defined in world.symbols ({', '.join(declared)})",
                    )
                symbols.append(symbol)
        held_out = table.get("held_out", False)
        if not isinstance(held_out, bool):
            raise WorldFileError(path, f"{where}.held_out", f"expected true or false, got {held_out!r}")
        params = {k: v for k, v in table.items() if k not in ("name", "sketch", "held_out")}
        tasks.append(Task(task_name, tuple(sketch), held_out, params))
    return WorldSpec(name=name, path=path, symbols=tuple(symbols), tasks=tuple(tasks), raw=data)


def load_world_spec(path_or_name: Path | str, expected_name: str | None = None) -> WorldSpec:
    """Load a world file by path, or a built-in one by name."""
    p = Path(path_or_name)
    if p.suffix != ".toml" and not p.exists():
        p = builtin_world_path(str(path_or_name))
    return parse_world_spec(read_toml(p), p, expected_name)
