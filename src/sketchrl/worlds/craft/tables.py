"""The crafting world's tables, read from its world file and checked.

:func:`load_craft_tables` turns the ``[kinds]``, ``[[recipes]]``, ``[[tools]]``,
``[generation]``, ``[features]``, ``[render]`` and per-task ``goal`` entries of a craft world
file (see ``craft.toml``) into :class:`CraftTables`: names, role flags and
small integer arrays that the numba kernels in :mod:`sketchrl.worlds.craft.kernels`
interpret. Every problem raises :class:`~sketchrl.spec.WorldFileError` naming
the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from sketchrl.spec import WorldFileError, WorldSpec, optional_choice, require

#: the world's own actions, in action-index order (STOP comes after them)
ACTION_NAMES = ("DOWN", "UP", "LEFT", "RIGHT", "USE")
#: index of USE; the actions before it are the moves
USE = ACTION_NAMES.index("USE")
#: moves: action/facing index -> (dx, dy)
MOVES = ((0, -1), (0, 1), (-1, 0), (1, 0))
#: most kinds a grid cell can hold (kind bit masks are int64 in the kernels)
MAX_SLOTS = 63


class FeatureWindows(NamedTuple):
    """``[features]`` of a craft world file: window sides in cells (odd: centred on the agent).

    ``view``: the one-hot window; ``window``: the window max-pooled in
    ``pool`` x ``pool`` blocks (``window`` a multiple of ``pool``);
    ``constant``: the value of the last feature (1.0; the authors' world has 0).
    """

    view: int
    window: int
    pool: int
    constant: float = 1.0

    @property
    def blocks(self) -> int:
        """Pooled blocks per side."""
        return self.window // self.pool


@dataclass(frozen=True)
class CraftTables:
    """Everything the craft interpreter needs, as names and integer tables.

    Kinds are numbered by slot: slot 0 is unused (and means "empty" on the grid),
    slot ``i + 1`` is ``kinds.order[i]``.
    """

    path: Path
    #: slot -> kind name ("" for slot 0)
    kind_names: tuple[str, ...]
    stations: tuple[str, ...]
    primitives: tuple[str, ...]
    items: tuple[str, ...]
    #: recipes in file order: (station slot, output slot, ((input slot, count), ...))
    recipes: tuple[tuple[int, int, tuple[tuple[int, int], ...]], ...]
    #: tools in file order: (item slot, cleared kind slot, consumed)
    tools: tuple[tuple[int, int, bool], ...]
    width: int
    height: int
    border: int
    start_facing: int
    #: treasure slot -> surround slot
    treasures: dict[int, int]
    #: the grid row (y) treasures are placed in
    treasure_row: int
    #: placement list: (slot, count) in order
    place: tuple[tuple[int, int], ...]
    #: per task: goal slot; treasure slot to place (0: none)
    task_goal: np.ndarray
    task_treasure: np.ndarray
    #: per sketch symbol (spec.symbols order): (verb, slot), verb "get" or "use"
    symbol_meaning: tuple[tuple[str, int], ...]
    glyphs: tuple[str, ...]
    colours: np.ndarray
    windows: FeatureWindows
    #: ``[rules] station_use``: "held" (each recipe of a station applies to what was held before the USE)
    #: or "in-turn" (one after another in file order, each to what the one before left: the authors')
    station_use: str = "held"

    # --- derived arrays for the kernels ---------------------------------
    @property
    def num_slots(self) -> int:
        return len(self.kind_names)

    def slot(self, name: str) -> int:
        """Slot number of a kind name (KeyError naming the known kinds)."""
        try:
            return self.kind_names.index(name, 1)
        except ValueError:
            raise KeyError(f"unknown kind {name!r}; known kinds: {', '.join(self.kind_names[1:])}") from None

    def kernel_arrays(self) -> dict[str, np.ndarray]:
        """Integer tables for the numba kernels (see :mod:`sketchrl.worlds.craft.kernels`)."""
        s = self.num_slots
        is_primitive = np.zeros(s, np.bool_)
        for name in self.primitives:
            is_primitive[self.slot(name)] = True
        # station slot -> its recipes (indices into the recipe arrays), file order
        per_station: dict[int, list[int]] = {}
        for r, (station, _, _) in enumerate(self.recipes):
            per_station.setdefault(station, []).append(r)
        max_per = max((len(v) for v in per_station.values()), default=0)
        station_recipes = np.full((s, max(max_per, 1)), -1, np.int32)
        station_nrec = np.zeros(s, np.int32)
        for station, rs in per_station.items():
            station_recipes[station, : len(rs)] = rs
            station_nrec[station] = len(rs)
        max_in = max((len(r[2]) for r in self.recipes), default=0)
        n_rec = max(len(self.recipes), 1)
        rec_output = np.zeros(n_rec, np.int32)
        rec_nin = np.zeros(n_rec, np.int32)
        rec_in_kind = np.zeros((n_rec, max(max_in, 1)), np.int32)
        rec_in_count = np.zeros((n_rec, max(max_in, 1)), np.int32)
        for r, (_, output, inputs) in enumerate(self.recipes):
            rec_output[r] = output
            rec_nin[r] = len(inputs)
            for j, (kind, count) in enumerate(inputs):
                rec_in_kind[r, j] = kind
                rec_in_count[r, j] = count
        # cleared kind -> tools that clear it (file order), -1 padded
        per_kind: dict[int, list[int]] = {}
        tool_consumed = np.zeros(s, np.bool_)
        for item, clears, consumed in self.tools:
            per_kind.setdefault(clears, []).append(item)
            tool_consumed[item] = consumed
        max_tools = max((len(v) for v in per_kind.values()), default=0)
        clear_tools = np.full((s, max(max_tools, 1)), -1, np.int32)
        for kind, items in per_kind.items():
            clear_tools[kind, : len(items)] = items
        treasure_surround = np.zeros(s, np.int32)
        for kind, surround in self.treasures.items():
            treasure_surround[kind] = surround
        return {
            "is_primitive": is_primitive,
            "station_recipes": station_recipes,
            "station_nrec": station_nrec,
            "rec_output": rec_output,
            "rec_nin": rec_nin,
            "rec_in_kind": rec_in_kind,
            "rec_in_count": rec_in_count,
            "clear_tools": clear_tools,
            "tool_consumed": tool_consumed,
            "station_in_turn": self.station_use == "in-turn",
            "treasure_surround": treasure_surround,
            "place_kind": np.array([k for k, _ in self.place] or [0], np.int32)[: len(self.place)],
            "place_count": np.array([c for _, c in self.place] or [0], np.int32)[: len(self.place)],
        }


def _name_list(table: dict[str, Any], key: str, path: Path, where: str) -> list[str]:
    value = require(table, key, list, path, where)
    if not all(isinstance(v, str) and v for v in value):
        raise WorldFileError(path, f"{where}.{key}", f"expected a list of non-empty names, got {value!r}")
    if len(set(value)) != len(value):
        dup = sorted({v for v in value if value.count(v) > 1})
        raise WorldFileError(path, f"{where}.{key}", f"duplicate names {dup}")
    return value


def _kind(name: Any, slots: dict[str, int], path: Path, key: str, role: str = "kind",
          allowed: list[str] | None = None) -> int:
    if not isinstance(name, str):
        raise WorldFileError(path, key, f"expected a kind name, got {name!r}")
    if name not in slots:
        raise WorldFileError(path, key, f"unknown {role} {name!r}; known kinds: {', '.join(slots)}")
    if allowed is not None and name not in allowed:
        raise WorldFileError(path, key, f"{name!r} is not a {role} (the {role}s are: {', '.join(allowed)})")
    return slots[name]


def _check_cycles(recipes: list[tuple[int, int, tuple[tuple[int, int], ...]]],
                  names: tuple[str, ...], path: Path) -> None:
    """Raise if some output is, transitively, one of its own inputs."""
    needs: dict[int, set[int]] = {}
    first: dict[int, int] = {}
    for r, (_, output, inputs) in enumerate(recipes):
        needs.setdefault(output, set()).update(k for k, _ in inputs)
        first.setdefault(output, r)
    state: dict[int, int] = {}  # 1: on the current path, 2: done

    def visit(kind: int, trail: list[int]) -> None:
        state[kind] = 1
        for nxt in sorted(needs.get(kind, ())):
            if state.get(nxt) == 1:
                loop = [*trail[trail.index(nxt):], nxt] if nxt in trail else [kind, nxt]
                chain = " <- ".join(names[k] for k in loop)
                raise WorldFileError(path, f"recipes[{first[kind]}]",
                                     f"recipe cycle: {chain} (an output is, transitively, its own input)")
            if state.get(nxt) is None:
                visit(nxt, [*trail, nxt])
        state[kind] = 2

    for kind in sorted(needs):
        if state.get(kind) is None:
            visit(kind, [kind])


def load_craft_tables(spec: WorldSpec) -> CraftTables:
    """Check the craft-specific part of ``spec`` and build :class:`CraftTables`."""
    data, path = spec.raw, spec.path
    order, slots, roles = _load_kinds(data, path)
    names = ("", *order)
    recipes = _load_recipes(data, path, slots, roles)
    _check_cycles(recipes, names, path)
    tools = _load_tools(data, path, slots, roles)
    gen = _load_generation(data, path, slots, names, tools)
    task_goal, task_treasure, meaning = _load_task_goals(spec, slots, roles, tools, gen.treasures)
    glyphs, colours = _load_render(data, path, slots, names)
    return CraftTables(
        path=path, kind_names=names, stations=tuple(roles["stations"]),
        primitives=tuple(roles["primitives"]), items=tuple(roles["items"]), recipes=tuple(recipes),
        tools=tuple(tools), width=gen.width, height=gen.height, border=gen.border,
        start_facing=gen.start_facing, treasures=gen.treasures, treasure_row=gen.treasure_row,
        place=gen.place, task_goal=task_goal, task_treasure=task_treasure, symbol_meaning=tuple(meaning),
        glyphs=tuple(glyphs), colours=colours, windows=_load_windows(data, path, gen.width, gen.height),
        station_use=_load_station_use(data, path),
    )


#: ``[rules] station_use`` values (optional; the first is the default)
STATION_USE = ("held", "in-turn")


def _load_station_use(data: dict[str, Any], path: Path) -> str:
    rules = data.get("rules", {})
    if not isinstance(rules, dict):
        raise WorldFileError(path, "rules", f"expected a table, got {type(rules).__name__}")
    return optional_choice(rules, "station_use", STATION_USE, path, "rules")


Recipe = tuple[int, int, tuple[tuple[int, int], ...]]
Tool = tuple[int, int, bool]


def _load_kinds(data: dict[str, Any], path: Path) -> tuple[list[str], dict[str, int], dict[str, list[str]]]:
    """``[kinds]``: the kind order, name -> slot, and the names of each role."""
    kinds = require(data, "kinds", dict, path, "")
    order = _name_list(kinds, "order", path, "kinds")
    if len(order) + 1 > MAX_SLOTS:
        raise WorldFileError(path, "kinds.order", f"at most {MAX_SLOTS - 1} kinds, got {len(order)}")
    slots = {name: i + 1 for i, name in enumerate(order)}
    roles: dict[str, list[str]] = {}
    for role in ("stations", "primitives", "items"):
        names = _name_list(kinds, role, path, "kinds")
        for j, name in enumerate(names):
            _kind(name, slots, path, f"kinds.{role}[{j}]")
        roles[role] = names
    for a, b in (("stations", "primitives"), ("stations", "items"), ("primitives", "items")):
        both = sorted(set(roles[a]) & set(roles[b]))
        if both:
            raise WorldFileError(path, f"kinds.{b}", f"{both} listed both as {a} and {b}")
    return order, slots, roles


def _load_recipes(data: dict[str, Any], path: Path, slots: dict[str, int],
                  roles: dict[str, list[str]]) -> list[Recipe]:
    """``[[recipes]]``: (station slot, output slot, ((input slot, count), ...)) in file order."""
    recipe_tables = require(data, "recipes", list, path, "")
    recipes: list[Recipe] = []
    for r, table in enumerate(recipe_tables):
        where = f"recipes[{r}]"
        if not isinstance(table, dict):
            raise WorldFileError(path, where, f"expected a table, got {table!r}")
        station = _kind(require(table, "station", str, path, where), slots, path, f"{where}.station",
                        "station", roles["stations"])
        output = _kind(require(table, "output", str, path, where), slots, path, f"{where}.output",
                       "item", roles["items"])
        inputs_table = require(table, "inputs", dict, path, where)
        if not inputs_table:
            raise WorldFileError(path, f"{where}.inputs", "a recipe needs at least one input")
        inputs = []
        for name, count in inputs_table.items():
            key = f"{where}.inputs.{name}"
            kind = _kind(name, slots, path, key)
            if name in roles["stations"]:
                raise WorldFileError(path, key, f"{name!r} is a station, not an inventory kind")
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                raise WorldFileError(path, key, f"expected a count >= 1, got {count!r}")
            inputs.append((kind, count))
        recipes.append((station, output, tuple(inputs)))
    return recipes


def _load_tools(data: dict[str, Any], path: Path, slots: dict[str, int], roles: dict[str, list[str]]) -> list[Tool]:
    """``[[tools]]``: (item slot, cleared kind slot, consumed) in file order."""
    tools: list[Tool] = []
    for t, table in enumerate(data.get("tools", [])):
        where = f"tools[{t}]"
        if not isinstance(table, dict):
            raise WorldFileError(path, where, f"expected a table, got {table!r}")
        item = _kind(require(table, "item", str, path, where), slots, path, f"{where}.item", "item",
                     roles["items"] + roles["primitives"])
        clears = _kind(require(table, "clears", str, path, where), slots, path, f"{where}.clears")
        consumed = require(table, "consumed", bool, path, where)
        tools.append((item, clears, consumed))
    return tools


@dataclass(frozen=True)
class _Generation:
    width: int
    height: int
    border: int
    start_facing: int
    treasures: dict[int, int]
    treasure_row: int
    place: tuple[tuple[int, int], ...]


def _positive_int(table: dict[str, Any], key: str, path: Path, where: str) -> int:
    value = require(table, key, int, path, where)
    if value < 1:
        raise WorldFileError(path, f"{where}.{key}", f"expected an integer >= 1, got {value}")
    return value


def _load_generation(data: dict[str, Any], path: Path, slots: dict[str, int], names: tuple[str, ...],
                     tools: list[Tool]) -> _Generation:
    """``[generation]``: grid size, border, start facing, treasures and the placement list."""
    gen = require(data, "generation", dict, path, "")
    width = require(gen, "width", int, path, "generation")
    height = require(gen, "height", int, path, "generation")
    if width < 4 or height < 4:
        raise WorldFileError(path, "generation", f"the grid must be at least 4 x 4, got {width} x {height}")
    border = _kind(require(gen, "border", str, path, "generation"), slots, path, "generation.border")
    for t, (_item, clears, _) in enumerate(tools):
        if clears == border:
            raise WorldFileError(path, f"tools[{t}].clears", f"the border kind {names[border]!r} cannot be cleared")
    facing_name = require(gen, "facing", str, path, "generation")
    if facing_name not in ACTION_NAMES[:USE]:
        raise WorldFileError(path, "generation.facing",
                             f"expected one of {', '.join(ACTION_NAMES[:USE])}, got {facing_name!r}")
    treasures: dict[int, int] = {}
    for t, table in enumerate(gen.get("treasures", [])):
        where = f"generation.treasures[{t}]"
        if not isinstance(table, dict):
            raise WorldFileError(path, where, f"expected a table, got {table!r}")
        kind = _kind(require(table, "kind", str, path, where), slots, path, f"{where}.kind")
        treasures[kind] = _kind(require(table, "surround", str, path, where), slots, path, f"{where}.surround")
    treasure_row = 1
    if treasures:
        treasure_row = require(gen, "treasure_row", int, path, "generation")
        if not 1 <= treasure_row <= height - 2:
            raise WorldFileError(path, "generation.treasure_row",
                                 f"the treasure row must be inside the border, 1..{height - 2}, got {treasure_row}")
    place: list[tuple[int, int]] = []
    for p, table in enumerate(require(gen, "place", list, path, "generation")):
        where = f"generation.place[{p}]"
        if not isinstance(table, dict):
            raise WorldFileError(path, where, f"expected a table, got {table!r}")
        kind = _kind(require(table, "kind", str, path, where), slots, path, f"{where}.kind")
        count = require(table, "count", int, path, where)
        if count < 0:
            raise WorldFileError(path, f"{where}.count", f"expected a count >= 0, got {count}")
        place.append((kind, count))
    interior = (width - 2) * (height - 2)
    needed = sum(c for _, c in place) + 1 + (9 if treasures else 0)
    if needed > interior:
        raise WorldFileError(path, "generation.place",
                             f"{needed} cells needed (placements, treasure and agent) but the interior has {interior}")
    return _Generation(width, height, border, ACTION_NAMES.index(facing_name), treasures, treasure_row, tuple(place))


def _load_windows(data: dict[str, Any], path: Path, width: int, height: int) -> FeatureWindows:
    """``[features]``: the sides of the one-hot window, the pooled window and its pooling blocks."""
    table = require(data, "features", dict, path, "")
    view = _positive_int(table, "view", path, "features")
    window = _positive_int(table, "window", path, "features")
    pool = _positive_int(table, "pool", path, "features")
    for key, side in (("view", view), ("window", window)):
        if side % 2 == 0:
            raise WorldFileError(path, f"features.{key}", f"a window centred on the agent has an odd side, got {side}")
    if window % pool:
        raise WorldFileError(path, "features.pool", f"the pooled window ({window}) must be a multiple of pool, got {pool}")
    constant = table.get("constant", 1.0)
    if isinstance(constant, bool) or not isinstance(constant, (int, float)) or not math.isfinite(constant):
        raise WorldFileError(path, "features.constant", f"the last feature's value must be a finite number, got {constant!r}")
    return FeatureWindows(view, window, pool, float(constant))


def _load_task_goals(spec: WorldSpec, slots: dict[str, int], roles: dict[str, list[str]], tools: list[Tool],
                     treasures: dict[int, int]) -> tuple[np.ndarray, np.ndarray, list[tuple[str, int]]]:
    """Per task: the goal slot and the treasure to place; per sketch symbol: (verb, slot)."""
    path = spec.path
    names = ("", *slots)
    task_goal = np.zeros(len(spec.tasks), np.int32)
    task_treasure = np.zeros(len(spec.tasks), np.int32)
    for t, task in enumerate(spec.tasks):
        key = f"tasks[{t}] ({task.name!r}).goal"
        if "goal" not in task.params:
            raise WorldFileError(path, key, "missing")
        goal = _kind(task.params["goal"], slots, path, key, "goal kind")
        task_goal[t] = goal
        task_treasure[t] = goal if goal in treasures else 0
    tool_items = [names[item] for item, _, _ in tools]
    meaning: list[tuple[str, int]] = []
    for symbol in spec.symbols:
        verb, _, obj = symbol.partition(" ")
        ok = (verb == "get" and obj in roles["primitives"]) or (
            verb == "use" and (obj in roles["stations"] or obj in tool_items))
        if not ok:
            t = next(j for j, task in enumerate(spec.tasks) if symbol in task.sketch)
            raise WorldFileError(
                path, f"tasks[{t}] ({spec.tasks[t].name!r}).sketch",
                f"symbol {symbol!r} means nothing in this world: symbols are 'get <primitive>' "
                f"({', '.join(roles['primitives'])}), 'use <station>' ({', '.join(roles['stations'])}) "
                f"or 'use <tool>' ({', '.join(tool_items) or 'no tools'})")
        meaning.append((verb, slots[obj]))
    return task_goal, task_treasure, meaning


def _load_render(data: dict[str, Any], path: Path, slots: dict[str, int],
                 names: tuple[str, ...]) -> tuple[list[str], np.ndarray]:
    """``[render]`` (optional): a glyph and an RGB colour per slot."""
    render = data.get("render", {})
    glyph_table = render.get("glyphs", {})
    colour_table = render.get("colours", {})
    glyphs = [" "] * len(names)
    colours = np.full((len(names), 3), 255, np.uint8)
    colours[0] = (235, 225, 200)
    for name, glyph in glyph_table.items():
        key = f"render.glyphs.{name}"
        slot = _kind(name, slots, path, key)
        if not isinstance(glyph, str) or len(glyph) != 1:
            raise WorldFileError(path, key, f"expected one character, got {glyph!r}")
        glyphs[slot] = glyph
    for slot in range(1, len(names)):
        if glyphs[slot] == " ":
            glyphs[slot] = names[slot][0]
    for name, rgb in colour_table.items():
        key = f"render.colours.{name}"
        slot = _kind(name, slots, path, key)
        if (not isinstance(rgb, list) or len(rgb) != 3
                or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in rgb)):
            raise WorldFileError(path, key, f"expected [r, g, b] in 0..255, got {rgb!r}")
        colours[slot] = rgb
    return glyphs, colours
