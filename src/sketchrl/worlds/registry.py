"""The one list of worlds: one :class:`WorldEntry` per world.

Env registration (``sketchrl/<Name>-v0`` in Gymnasium), the CLI (``train``,
``play``, ``demo``, ``bench``) and :func:`sketchrl.env.make_world` all read
this registry; nothing else names the worlds. A world defined outside the
package joins with :func:`register_world`::

    register_world(WorldEntry(name="corridor", gym_id="corridor/Corridor-v0",
                              world_class="corridor.world:CorridorWorld",
                              world_file="/path/to/corridor.toml"))

Classes and solvers are ``"module:Class"`` strings imported on first use, so
that listing the worlds never imports MuJoCo (cliff) or compiles a kernel.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from sketchrl.worlds.base import World

ACTION_KINDS = ("discrete", "continuous")
#: where Gymnasium finds the envs of every registered world
ENV_ENTRY_POINT = "sketchrl.env:SketchEnv"
VECTOR_ENTRY_POINT = "sketchrl.env:SketchVectorEnv"


@dataclass(frozen=True)
class WorldEntry:
    """What the library needs to know of a world.

    ``world_class`` and ``solver`` are ``"module:Class"`` import paths; the
    solver (optional) is built as ``Solver(core_env)`` and answers
    ``act(rows=None) -> actions``. ``world_file`` is the world file used when
    none is given; None means the built-in ``sketchrl/worlds/<name>/<name>.toml``.
    ``demo_tasks`` are the tasks ``sketchrl demo`` plays by default (empty:
    the first four of the world file).
    """

    name: str
    gym_id: str
    world_class: str
    action_kind: Literal["discrete", "continuous"] = "discrete"
    solver: str | None = None
    demo_tasks: tuple[str, ...] = ()
    world_file: str | Path | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name or not self.name.isidentifier():
            raise ValueError(f"world name must be a Python identifier, got {self.name!r}")
        if self.action_kind not in ACTION_KINDS:
            raise ValueError(f"world {self.name!r}: action_kind must be one of {ACTION_KINDS}, "
                             f"got {self.action_kind!r}")
        for field, value in (("world_class", self.world_class), ("solver", self.solver)):
            if value is not None and value.count(":") != 1:
                raise ValueError(f"world {self.name!r}: {field} must be 'module:Class', got {value!r}")

    def load_class(self) -> type[World]:
        return _import(self.world_class)

    def load_solver(self) -> type:
        if self.solver is None:
            raise ValueError(f"no scripted solver for world {self.name!r}; solvers: {', '.join(solver_worlds())}")
        return _import(self.solver)

    def world_file_path(self) -> Path:
        """The default world file: the entry's own, else the package's ``<name>/<name>.toml``."""
        if self.world_file is not None:
            return Path(self.world_file)
        return Path(str(resources.files(__package__).joinpath(self.name, f"{self.name}.toml")))

    def shipped_variants(self) -> tuple[str, ...]:
        """Names of the other world files shipped for this world: ``<name>/<name>_<variant>.toml``."""
        folder = resources.files(__package__).joinpath(self.name)
        if not folder.is_dir():
            return ()
        prefix = f"{self.name}_"
        return tuple(sorted(f.name[len(prefix):-len(".toml")] for f in folder.iterdir()
                            if f.name.startswith(prefix) and f.name.endswith(".toml")))

    def resolve_world_file(self, world_file: str | Path | None) -> Path:
        """The world file to load: the default for None, the shipped variant for a bare name
        (``"authors"`` -> ``<name>/<name>_authors.toml``), else the path as given."""
        if world_file is None:
            return self.world_file_path()
        text = str(world_file)
        if "/" in text or "\\" in text or text.endswith(".toml") or Path(text).exists():
            return Path(text)
        variants = self.shipped_variants()
        if text not in variants:
            raise ValueError(f"world file {text!r}: not a path, and world {self.name!r} ships no variant of that "
                             f"name (shipped: {', '.join(variants) or 'none'}; a path needs a '/' or '.toml')")
        return Path(str(resources.files(__package__).joinpath(self.name, f"{self.name}_{text}.toml")))


def _import(target: str) -> Any:
    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)


BUILTIN_WORLDS = (
    WorldEntry("craft", "sketchrl/Craft-v0", "sketchrl.worlds.craft.world:CraftWorld",
               solver="sketchrl.worlds.craft.solver:CraftSolver",
               demo_tasks=("make plank", "make bed", "make shears", "get gold", "get gem"),
               description="2-D crafting grid: gather, craft at stations, bridge water, cut stone"),
    WorldEntry("maze", "sketchrl/Maze-v0", "sketchrl.worlds.maze.world:MazeWorld",
               solver="sketchrl.worlds.maze.solver:MazeSolver",
               description="rooms, doors and keys; sketches are walks from room to room"),
    WorldEntry("cliff", "sketchrl/Cliff-v0", "sketchrl.worlds.cliff.world:CliffWorld",
               action_kind="continuous",
               description="MuJoCo ant walking a raised, narrow path; sketches are its segments"),
)

_ENTRIES: dict[str, WorldEntry] = {e.name: e for e in BUILTIN_WORLDS}


def register_world(entry: WorldEntry, replace: bool = False) -> WorldEntry:
    """Add ``entry`` to the registry and register its Gymnasium id.

    Registering the same entry again is a no-op; a different entry under a
    name or Gymnasium id already taken is refused unless ``replace``.
    """
    import gymnasium as gym

    old = _ENTRIES.get(entry.name)
    if old is not None and old != entry:
        if not replace:
            raise ValueError(f"a world named {entry.name!r} is already registered ({old.world_class}); "
                             "pass replace=True to replace it")
        gym.registry.pop(old.gym_id, None)
    clash = [e.name for e in _ENTRIES.values() if e.gym_id == entry.gym_id and e.name != entry.name]
    if clash:
        raise ValueError(f"Gymnasium id {entry.gym_id!r} is already the id of world {clash[0]!r}")
    _ENTRIES[entry.name] = entry
    _register_gym(entry)
    return entry


def unregister_world(name: str) -> None:
    """Remove a world (and its Gymnasium id); for tests and plug-ins that clean up."""
    import gymnasium as gym

    entry = _ENTRIES.pop(world_entry(name).name)
    gym.registry.pop(entry.gym_id, None)


def _register_gym(entry: WorldEntry) -> None:
    import gymnasium as gym

    if entry.gym_id in gym.registry:
        return
    gym.register(id=entry.gym_id, entry_point=ENV_ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT,
                 kwargs={"world": entry.name}, max_episode_steps=None, disable_env_checker=False)


def register_gym_envs() -> None:
    """Register the Gymnasium id of every world in the registry (idempotent)."""
    for entry in _ENTRIES.values():
        _register_gym(entry)


def world_entry(name: str) -> WorldEntry:
    """The entry of world ``name``; a clear error listing the known worlds otherwise."""
    try:
        return _ENTRIES[name]
    except KeyError:
        raise ValueError(f"unknown world {name!r}; known worlds: {', '.join(_ENTRIES)}") from None


def world_names() -> tuple[str, ...]:
    return tuple(_ENTRIES)


def world_entries() -> tuple[WorldEntry, ...]:
    return tuple(_ENTRIES.values())


def solver_worlds() -> tuple[str, ...]:
    """Names of the worlds with a scripted solver."""
    return tuple(e.name for e in _ENTRIES.values() if e.solver is not None)
