"""The maze world (the paper's "light" world, docs/paper.md section 4), N copies at once.

Description
    Rooms of 6 x 6 cells (``[maze] room_size``) on a board, joined by doors
    that may be locked; a locked door opens when the agent picks up its key.
    A task's sketch is a walk from room to room (``left``, ``right``, ``up``,
    ``down``); the goal is to end in the room the walk leads to.

Action Space
    ``Discrete(6)`` through the env: 0 DOWN, 1 UP, 2 LEFT, 3 RIGHT, 4 USE
    (pick up the keys on the agent's cell), 5 STOP (added by the sketch layer).

Observation Space
    ``{"features": Box(0, D, (12,)), "task": Discrete(10), "symbol":
    Discrete(4)}``: three groups of four directional sensors (locked doors,
    open doors, keys), described under Conventions below; ``D`` is the
    largest door count a task can produce.

Rewards
    The world pays nothing per step; the sketch layer pays 1 at the final
    STOP when the agent is in the goal room, else 0.

Starting State
    Per episode, drawn from the copy's stream (:mod:`sketchrl.rng`): the
    board (the walk's bounding box plus 0..``extra_rooms_max`` rooms on each
    side), a door on every wall the walk crosses, keys, extra doors; the
    agent at the centre of the start room.

Episode End
    Termination: the final STOP of the sketch. Truncation: 100 steps (or a
    forced STOP after 15 steps of one subtask), from the sketch layer.

Registered Tasks
    ``sketchrl/Maze-v0`` with ``task=`` one of ``room 1`` .. ``room 10``
    (each a two- or three-room walk, in ``maze.toml``).

Conventions
-----------
* Cells are indexed ``[x, y]`` with ``y`` pointing **up**: DOWN is ``y - 1``,
  UP is ``y + 1``, LEFT is ``x - 1``, RIGHT is ``x + 1`` (as in the crafting
  world). The same unit moves, read from ``[maze.moves]`` of the world file,
  define the walk steps of the sketches: the room "up" of room ``(rx, ry)``
  is ``(rx, ry + 1)``.
* Rooms are ``S x S`` cells (``S = room_size``, 6) sharing their walls: room
  ``(rx, ry)`` spans cells ``S*rx .. S*(rx+1)`` on each axis, the first and
  last being walls, so a board of ``rooms_x x rooms_y`` rooms has
  ``(S*rooms_x + 1) x (S*rooms_y + 1)`` cells and a cell is a wall exactly
  when ``x % S == 0`` or ``y % S == 0`` (unless it is a door). The centre of
  a room is its cell ``S // 2`` on each axis, counted from its lower-left wall.
* The start room is where the walk begins; the agent starts at its centre.
  The goal room is where the walk ends. The board is the walk's bounding box
  plus 0..``extra_rooms_max`` rooms on each side, drawn independently.
* A door sits mid-wall on every wall the walk crosses (at the cell of the
  shared wall on the line through both room centres). With probability
  ``key_probability`` it gets a key in the room before it (the room the walk
  leaves through it) at centre + (dx, dy), dx and dy drawn from
  ``key_offset_min .. key_offset_max``. Extra doors follow the rule in the
  world file (``extra_door_rooms``: by default the direction is drawn first,
  then a room with a neighbour that way; ``"has-all-neighbours"`` draws the
  room first, among those with a neighbour in every listed direction, then
  the direction, as the authors' light world); an extra door's key lies in
  the room the try started from. A door is impassable while its key lies on
  the board; USE while standing on a key picks it up (all keys on that cell,
  if several share it) and opens their doors. With ``shared_key_cell =
  "last"`` a key drawn on another key's cell replaces it instead, and that
  door is open from the start (the authors' keys are a dict keyed by cell). USE anywhere else does nothing. Keys do not block moves.
* Features (12 floats): three groups of four directional sensors, in this
  order: locked doors (0-3), open doors (4-7), keys (8-11). In each group
  the sensors are [x_obj <= x, x_obj >= x, y_obj <= y, y_obj >= y] (the
  object lies left of / right of / below / above the agent, or level with it);
  each reads the sum over its objects of ``max(0, R - d) / R`` with ``d`` the
  euclidean distance in cells and ``R = sensor_radius``. An object on the
  agent's own cell (distance 0) adds 1 to all four sensors of its group; an
  object level with the agent on one axis adds to both sensors of that axis,
  e.g. a door straight to the right adds to ``x >=``, ``y <=`` and ``y >=``.
* What is sensed: a door only from the two rooms it joins, a key only from
  its own room. For this, an agent standing in a doorway is in the room to
  the right of a door in a vertical wall and above a door in a horizontal
  wall (its room is ``(x // S, y // S)``). With ``[maze] doorway_sensing =
  "door"`` (optional; default ``"room"``) an agent in a doorway senses that
  door alone (1 on the four sensors of its group) and no key, as in the
  authors' light world (``worlds/light.py`` skips every other object from a
  wall cell).
* Goal: the agent is in the goal room, by the same rule as for sensing: the
  room of cell ``(x, y)`` is ``(x // S, y // S)``, so a doorway in the goal
  room's left or lower wall counts (as in the authors' code, where reaching
  the door of the next room to the right or above already completes a move).

All randomness of copy ``i`` comes from ``states[i]`` (:mod:`sketchrl.rng`), so
a batch seeded ``s, s+1, ...`` builds, copy for copy, the mazes of single
worlds seeded ``s, s+1, ...``. The hot paths (reset, step, features, goal
test) are serial numba kernels over the copies in :mod:`sketchrl.worlds.maze.kernels`
(threads cost more than they save here, see benchmarks/RESULTS.md); no per-cell board array is stored
(walls follow from the cell coordinates), only per-copy door and key lists
sized for the largest maze any task of the world file can produce.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sketchrl.spec import WorldFileError, WorldSpec, optional_choice, require
from sketchrl.worlds.base import World
from sketchrl.worlds.maze.kernels import (
    FEATURE_FIELDS,
    LOCKED_DOOR,
    OPEN_DOOR,
    STEP_FIELDS,
    WALL,
    MazeLayout,
    MazeState,
    features_kernel,
    in_goal_kernel,
    reset_kernel,
    step_kernel,
)
from sketchrl.worlds.maze.render import maze_ansi, maze_rgb

#: the world's actions, in index order (STOP is ``len(ACTION_NAMES)``), as in the crafting world;
#: a move action's step is the direction of the same name, lower-cased, in ``[maze.moves]``
ACTION_NAMES = ("DOWN", "UP", "LEFT", "RIGHT", "USE")
USE = ACTION_NAMES.index("USE")
MOVE_NAMES = tuple(a.lower() for a in ACTION_NAMES[:USE])

FEATURE_GROUPS = ("locked doors", "open doors", "keys")
SENSOR_NAMES = ("x<=", "x>=", "y<=", "y>=")
FEATURE_NAMES = tuple(f"{g} {s}" for g in FEATURE_GROUPS for s in SENSOR_NAMES)
#: ``[maze] doorway_sensing`` values (optional key, default "room")
DOORWAY_SENSING = ("room", "door")
#: ``[maze] extra_door_rooms`` values (optional key, default "has-neighbour")
EXTRA_DOOR_ROOMS = ("has-neighbour", "has-all-neighbours")
#: ``[maze] shared_key_cell`` values (optional key, default "both")
SHARED_KEY_CELL = ("both", "last")
#: the tiles a picture of the maze shows, each with a glyph and colour in ``[render]``
TILES = ("wall", "floor", "goal", "locked_door", "open_door", "key", "agent")


@dataclass(frozen=True)
class MazeConfig:
    """The ``[maze]`` table of a world file, checked."""

    room_size: int
    extra_rooms_max: int
    key_probability: float
    extra_door_tries_per_room: int
    extra_door_directions: tuple[str, ...]
    extra_door_key_probability: float
    key_offset_min: int
    key_offset_max: int
    sensor_radius: float
    #: what an agent standing in a doorway senses: "room" (the objects of its room, the room
    #: right of / above the wall) or "door" (that door alone, as the authors' light world)
    doorway_sensing: str
    #: which room an extra door starts from: "has-neighbour" (the direction first, then a room with a
    #: neighbour that way) or "has-all-neighbours" (first a room with a neighbour in every one of
    #: ``extra_door_directions``, then the direction, as the authors' light world)
    extra_door_rooms: str
    #: two keys drawn on one cell: "both" (both lie there, one USE picks up both) or "last" (the later
    #: replaces the earlier, whose door is then open from the start, as the authors' light world)
    shared_key_cell: str
    moves: Mapping[str, tuple[int, int]]
    glyphs: Mapping[str, str]
    colours: Mapping[str, tuple[int, int, int]]

    @property
    def centre(self) -> int:
        return self.room_size // 2


def _int(table: Mapping[str, Any], key: str, path, where: str, low: int) -> int:
    value = require(table, key, int, path, where)
    if value < low:
        raise WorldFileError(path, f"{where}.{key}", f"must be >= {low}, got {value}")
    return value


def _probability(table: Mapping[str, Any], key: str, path, where: str) -> float:
    value = float(require(table, key, (int, float), path, where))
    if not 0.0 <= value <= 1.0:
        raise WorldFileError(path, f"{where}.{key}", f"a probability must be in [0, 1], got {value}")
    return value


def load_maze_config(spec: WorldSpec) -> MazeConfig:
    """Read and check the maze tables of ``spec``; errors name the file and key."""
    path, where = spec.path, "maze"
    table = require(spec.raw, "maze", dict, path, "")
    room_size = _int(table, "room_size", path, where, 3)

    moves_table = require(table, "moves", dict, path, where)
    moves: dict[str, tuple[int, int]] = {}
    for name, move in moves_table.items():
        ok = (isinstance(move, list) and len(move) == 2
              and all(isinstance(v, int) and not isinstance(v, bool) for v in move)
              and abs(move[0]) + abs(move[1]) == 1)
        if not ok:
            raise WorldFileError(path, f"maze.moves.{name}",
                                 f"a move is a unit step [dx, dy] like [1, 0] or [0, -1], got {move!r}")
        moves[name] = (move[0], move[1])
    for name in MOVE_NAMES:
        if name not in moves:
            raise WorldFileError(path, "maze.moves", f"missing {name!r}, the move of action {name.upper()}")
    for symbol in spec.symbols:
        if symbol not in moves:
            users = [k for k, t in enumerate(spec.tasks) if symbol in t.sketch]
            key = (f"tasks[{users[0]}] ({spec.tasks[users[0]].name!r}).sketch" if users
                   else "world.symbols")
            raise WorldFileError(path, key,
                                 f"symbol {symbol!r} is not a direction of [maze.moves] ({', '.join(moves)})")

    directions = require(table, "extra_door_directions", list, path, where)
    if not directions:
        raise WorldFileError(path, "maze.extra_door_directions", "empty list")
    for d in directions:
        if d not in moves:
            raise WorldFileError(path, "maze.extra_door_directions",
                                 f"{d!r} is not a direction of [maze.moves] ({', '.join(moves)})")

    lo = require(table, "key_offset_min", int, path, where)
    hi = require(table, "key_offset_max", int, path, where)
    centre = room_size // 2
    if lo > hi:
        raise WorldFileError(path, "maze.key_offset_min", f"greater than key_offset_max ({lo} > {hi})")
    if centre + lo < 1 or centre + hi > room_size - 1:
        raise WorldFileError(path, "maze.key_offset_min",
                             f"keys at centre {centre} + {lo}..{hi} would leave the room's floor 1..{room_size - 1}")
    radius = float(require(table, "sensor_radius", (int, float), path, where))
    if not radius > 0:
        raise WorldFileError(path, "maze.sensor_radius", f"must be > 0, got {radius}")
    doorway_sensing = optional_choice(table, "doorway_sensing", DOORWAY_SENSING, path, where)
    extra_door_rooms = optional_choice(table, "extra_door_rooms", EXTRA_DOOR_ROOMS, path, where)
    shared_key_cell = optional_choice(table, "shared_key_cell", SHARED_KEY_CELL, path, where)
    glyphs, colours = _load_render(spec)
    return MazeConfig(
        room_size=room_size,
        extra_rooms_max=_int(table, "extra_rooms_max", path, where, 0),
        key_probability=_probability(table, "key_probability", path, where),
        extra_door_tries_per_room=_int(table, "extra_door_tries_per_room", path, where, 0),
        extra_door_directions=tuple(directions),
        extra_door_key_probability=_probability(table, "extra_door_key_probability", path, where),
        key_offset_min=lo,
        key_offset_max=hi,
        sensor_radius=radius,
        doorway_sensing=doorway_sensing,
        extra_door_rooms=extra_door_rooms,
        shared_key_cell=shared_key_cell,
        moves=moves,
        glyphs=glyphs,
        colours=colours,
    )


def _load_render(spec: WorldSpec) -> tuple[dict[str, str], dict[str, tuple[int, int, int]]]:
    path = spec.path
    render = require(spec.raw, "render", dict, path, "")
    glyph_table = require(render, "glyphs", dict, path, "render")
    colour_table = require(render, "colours", dict, path, "render")
    glyphs: dict[str, str] = {}
    colours: dict[str, tuple[int, int, int]] = {}
    for tile in TILES:
        glyph = require(glyph_table, tile, str, path, "render.glyphs")
        if len(glyph) != 1:
            raise WorldFileError(path, f"render.glyphs.{tile}", f"a glyph is one character, got {glyph!r}")
        glyphs[tile] = glyph
        colour = require(colour_table, tile, list, path, "render.colours")
        if len(colour) != 3 or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255
                                       for c in colour):
            raise WorldFileError(path, f"render.colours.{tile}", f"expected [r, g, b] in 0..255, got {colour!r}")
        colours[tile] = (colour[0], colour[1], colour[2])
    return glyphs, colours


# --- the world ---------------------------------------------------------------------


class MazeWorld(World):
    """``num_envs`` mazes: rooms, doors, keys and an agent walking to a goal room."""

    name = "maze"
    action_names = ACTION_NAMES
    feature_size = len(FEATURE_NAMES)
    feature_names = FEATURE_NAMES
    feature_low = 0.0

    def __init__(self, spec: WorldSpec, num_envs: int):
        super().__init__(spec, num_envs)
        cfg = self.config = load_maze_config(spec)
        n, s = self.num_envs, cfg.room_size

        # per-task walks (the sketches read as unit moves) and their bounding boxes
        lengths = [len(t.sketch) for t in spec.tasks]
        self._walk_dx = np.zeros((len(spec.tasks), max(lengths)), np.int64)
        self._walk_dy = np.zeros_like(self._walk_dx)
        self._walk_len = np.array(lengths, np.int64)
        self._bbox = np.zeros((len(spec.tasks), 4), np.int64)  # min x, max x, min y, max y (rooms)
        for t, task in enumerate(spec.tasks):
            x = y = 0
            xs, ys = [0], [0]
            for k, symbol in enumerate(task.sketch):
                dx, dy = cfg.moves[symbol]
                self._walk_dx[t, k], self._walk_dy[t, k] = dx, dy
                x, y = x + dx, y + dy
                xs.append(x)
                ys.append(y)
            self._bbox[t] = (min(xs), max(xs), min(ys), max(ys))
        span_x = self._bbox[:, 1] - self._bbox[:, 0] + 1 + 2 * cfg.extra_rooms_max
        span_y = self._bbox[:, 3] - self._bbox[:, 2] + 1 + 2 * cfg.extra_rooms_max
        #: the largest board any task can give, in rooms and in cells
        self.max_rooms = (int(span_x.max()), int(span_y.max()))
        self.max_board = (s * self.max_rooms[0] + 1, s * self.max_rooms[1] + 1)
        extra = np.where((span_x > 1) & (span_y > 1), cfg.extra_door_tries_per_room * np.minimum(span_x, span_y), 0)
        #: room for the doors (and keys) of the largest maze
        self.max_doors = int((self._walk_len + extra).max())
        self.feature_high = float(self.max_doors)

        self._move_dx = np.array([cfg.moves[m][0] for m in MOVE_NAMES], np.int64)
        self._move_dy = np.array([cfg.moves[m][1] for m in MOVE_NAMES], np.int64)
        self._extra_dx = np.array([cfg.moves[d][0] for d in cfg.extra_door_directions], np.int64)
        self._extra_dy = np.array([cfg.moves[d][1] for d in cfg.extra_door_directions], np.int64)

        md = self.max_doors
        #: rooms_x, rooms_y of each copy's board
        self.rooms = np.ones((n, 2), np.int64)
        #: start room and goal room (room coordinates)
        self.start_room = np.zeros((n, 2), np.int64)
        self.goal_room = np.zeros((n, 2), np.int64)
        #: agent cell
        self.pos = np.full((n, 2), s // 2, np.int64)
        self.n_doors = np.zeros(n, np.int64)
        self.door_x = np.zeros((n, md), np.int64)
        self.door_y = np.zeros((n, md), np.int64)
        #: the two rooms a door joins: (rx_a, ry_a, rx_b, ry_b), a being the room before it
        self.door_rooms = np.zeros((n, md, 4), np.int64)
        self.door_locked = np.zeros((n, md), bool)
        self.n_keys = np.zeros(n, np.int64)
        self.key_x = np.zeros((n, md), np.int64)
        self.key_y = np.zeros((n, md), np.int64)
        #: index (into the copy's door list) of the door a key opens
        self.key_door = np.zeros((n, md), np.int64)
        #: False once picked up
        self.key_alive = np.zeros((n, md), bool)

        #: the kernels' view of the state (same arrays as the attributes above)
        self.state = MazeState(self.rooms, self.start_room, self.goal_room, self.pos, self.n_doors, self.door_x,
                               self.door_y, self.door_rooms, self.door_locked, self.n_keys, self.key_x,
                               self.key_y, self.key_door, self.key_alive)
        self._layout = MazeLayout(
            self._walk_dx, self._walk_dy, self._walk_len, self._bbox, self._extra_dx, self._extra_dy,
            room_size=cfg.room_size, extra_rooms_max=cfg.extra_rooms_max,
            extra_door_tries=cfg.extra_door_tries_per_room, key_probability=cfg.key_probability,
            extra_door_key_probability=cfg.extra_door_key_probability,
            key_offset_min=cfg.key_offset_min, key_offset_max=cfg.key_offset_max,
            extra_rooms_all=cfg.extra_door_rooms == "has-all-neighbours",
            extra_margin_lo_x=max(0, -int(self._extra_dx.min())), extra_margin_hi_x=max(0, int(self._extra_dx.max())),
            extra_margin_lo_y=max(0, -int(self._extra_dy.min())), extra_margin_hi_y=max(0, int(self._extra_dy.max())),
            key_replaces=cfg.shared_key_cell == "last")
        self._state_t, self._layout_t = tuple(self.state), tuple(self._layout)
        self._step_state = tuple(getattr(self.state, f) for f in STEP_FIELDS)
        self._feature_state = tuple(getattr(self.state, f) for f in FEATURE_FIELDS)

        self._all_rows = np.arange(n, dtype=np.int64)
        self._reward = np.zeros(n, np.float32)
        self._terminated = np.zeros(n, bool)
        self._goal = np.zeros(n, bool)

    # --- simulation -------------------------------------------------------------
    @property
    def board_size(self) -> np.ndarray:
        """(N, 2): each copy's board width and height in cells."""
        return self.config.room_size * self.rooms + 1

    def reset(self, mask: np.ndarray, tasks: np.ndarray, states: np.ndarray) -> None:
        reset_kernel(np.asarray(mask, bool), np.asarray(tasks, np.int64), states, self._layout_t, self._state_t)

    def step(self, actions: Any, acting: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        actions = np.asarray(actions)
        if actions.dtype.kind not in "iu":
            raise ValueError(f"maze actions must be integers, got dtype {actions.dtype}")
        if actions.shape != (self.num_envs,) or np.shape(acting) != (self.num_envs,):
            raise ValueError(f"expected actions and acting of shape ({self.num_envs},), "
                             f"got {actions.shape} and {np.shape(acting)}")
        bad = step_kernel(actions.astype(np.int64, copy=False), np.asarray(acting, bool), USE, self._move_dx,
                          self._move_dy, self.config.room_size, *self._step_state)
        if bad:
            wrong = actions[acting & ((actions < 0) | (actions > USE))]
            names = ", ".join(f"{i}={a}" for i, a in enumerate(ACTION_NAMES))
            raise ValueError(f"maze action {int(wrong[0])} out of range [0, {USE}] ({names}); "
                             f"{bad} copies had an invalid action (none of them moved)")
        return self._reward, self._terminated

    def goal_reached(self, tasks: np.ndarray) -> np.ndarray:
        """Whether each agent stands inside its goal room (fixed when the copy was reset for its task)."""
        in_goal_kernel(self.config.room_size, self.pos, self.goal_room, self._goal)
        return self._goal

    def write_features(self, out: np.ndarray, rows: np.ndarray | None = None) -> None:
        rows = self._all_rows if rows is None else self.checked_rows(rows)
        if out.ndim != 2 or out.shape != (rows.shape[0], self.feature_size):
            raise ValueError(f"out must have shape ({rows.shape[0]}, {self.feature_size}), got {out.shape}")
        features_kernel(out, rows, self.config.room_size, self.config.sensor_radius,
                        self.config.doorway_sensing == "door", *self._feature_state)

    # --- inspection (Python, one copy; for rendering, solvers and tests) ------------
    def room_of(self, x: int, y: int) -> tuple[int, int]:
        """The room a cell belongs to for sensing (doorways: the room right of / above the wall)."""
        s = self.config.room_size
        return x // s, y // s

    def board(self, i: int) -> np.ndarray:
        """(W, H) int8 cell codes of copy ``i``: FLOOR, WALL, LOCKED_DOOR, OPEN_DOOR."""
        s = self.config.room_size
        w, h = (int(v) for v in self.board_size[i])
        grid = np.zeros((w, h), np.int8)
        grid[::s, :] = WALL
        grid[:, ::s] = WALL
        for d in range(int(self.n_doors[i])):
            grid[self.door_x[i, d], self.door_y[i, d]] = LOCKED_DOOR if self.door_locked[i, d] else OPEN_DOOR
        return grid

    def keys(self, i: int) -> list[tuple[int, int, int]]:
        """Keys still on the board of copy ``i``: (x, y, door index)."""
        return [(int(self.key_x[i, k]), int(self.key_y[i, k]), int(self.key_door[i, k]))
                for k in range(int(self.n_keys[i])) if self.key_alive[i, k]]

    def doors(self, i: int) -> list[tuple[int, int, bool]]:
        """Doors of copy ``i``: (x, y, locked)."""
        return [(int(self.door_x[i, d]), int(self.door_y[i, d]), bool(self.door_locked[i, d]))
                for d in range(int(self.n_doors[i]))]

    # --- rendering ----------------------------------------------------------------
    def render_ansi(self, i: int) -> str:
        return maze_ansi(self, i)

    def render_rgb(self, i: int) -> np.ndarray:
        return maze_rgb(self, i)
