"""The crafting world (docs/paper.md section 3): N copies stepped together by numba kernels.

Description
    A 10 x 10 grid (``[generation]`` of ``craft.toml``) walled by a border,
    with raw materials (wood, grass, iron, gold, gem), workshops (toolshed,
    workbench, factory) and obstacles (water, stone). The agent gathers
    materials, turns them into items at the workshops by the recipes of the
    world file, and uses tools (a bridge over water, an axe through stone)
    to reach the treasures.

Action Space
    ``Discrete(6)`` through the env: 0 DOWN, 1 UP, 2 LEFT, 3 RIGHT, 4 USE,
    5 STOP (added by the sketch layer, :mod:`sketchrl.sketch`).

Observation Space
    ``{"features": Box(0, 64, (1076,)), "task": Discrete(10), "symbol":
    Discrete(S)}``: a one-hot ``view`` x ``view`` window around the agent, a
    ``window`` x ``window`` window max-pooled in ``pool`` x ``pool`` blocks
    (``[features]`` of the world file: 5, 25, 5), the inventory counts, the
    facing and a constant 1 (layout in :mod:`sketchrl.worlds.craft.kernels`).
    Also offered sparse (:meth:`CraftWorld.write_active`).

Rewards
    The world pays nothing per step; the sketch layer pays 1 at the final
    STOP when the task's goal kind is in the inventory, else 0.

Starting State
    An empty grid inside the border; for a treasure task the treasure in row
    ``[generation] treasure_row`` (1) at a random column, its empty
    neighbours filled with its surround (water around gold, stone around
    gem); then the placement list of the world file at random free cells;
    the agent at a random free cell facing ``[generation] facing`` (DOWN).
    All draws come from the copy's stream (:mod:`sketchrl.rng`).

Episode End
    Termination: the final STOP of the sketch. Truncation: 100 steps (or a
    forced STOP after 15 steps of one subtask), from the sketch layer.

Registered Tasks
    ``sketchrl/Craft-v0`` with ``task=`` one of: make plank, make stick,
    make cloth, make rope, make bridge, make bed, make axe, make shears,
    get gold, get gem (make bed and make axe are ``held_out``, for the
    zero-shot experiments); each task's sketch and goal are in ``craft.toml``.

State, one row per copy: ``grid`` int8 (N, W, H) indexed ``[x, y]`` holding
kind slots (0 = empty; the outer ring is the border kind), agent position
``px``, ``py``, ``facing`` (0 DOWN = y - 1, 1 UP = y + 1, 2 LEFT = x - 1,
3 RIGHT = x + 1) and ``inventory`` int32 (N, S) of counts per slot.

Actions: DOWN, UP, LEFT, RIGHT, USE. A move always turns the agent and moves
it only into an empty cell. USE acts on the faced cell: a primitive is picked
up; at a station every recipe of that station whose inputs are held at the
moment of USE is applied once, in file order (if recipes of one station share
an input, the earlier one gets it; with ``[rules] station_use = "in-turn"``,
as the authors' world, each recipe is checked against what the earlier ones
left, so wood + iron at the workbench gives a stick and then shears); facing
a kind a held tool clears empties the cell (and uses the tool up if it is
consumed); anything else does nothing.
Everything - kinds, recipes, tools, generation - comes from the world file
(``craft.toml``), read by :mod:`sketchrl.worlds.craft.tables`.

Features: 1076 floats for the built-in file; the exact layout (windows
centred on the agent: cell (2, 2) of the 5 x 5 window, (12, 12) of the 25 x 25
one) is documented in :mod:`sketchrl.worlds.craft.kernels`. The last slot is a
constant 1.0.

Speed (no per-copy Python anywhere): the kernels keep, per copy, the list of
non-empty interior cells and a version number bumped by every grid or
inventory change, and key each copy's features by (position, facing,
version). :meth:`CraftWorld.write_features` with ``rows=None`` into the same
array as last time skips copies whose key did not change, moves only the
facing entry after a turn, and otherwise clears only the entries it wrote
last time (a row has ~30 nonzeros of 1076) - so the caller must not write
into that array in between (or must call
:meth:`CraftWorld.forget_feature_buffer`). :meth:`CraftWorld.write_active`
serves a per-copy cache of the sorted sparse lists. After editing ``grid`` or
``inventory`` by hand (tests, puzzles), call :meth:`CraftWorld.refresh`.
"""

from __future__ import annotations

import numpy as np

from sketchrl.spec import WorldSpec
from sketchrl.worlds.base import World
from sketchrl.worlds.craft import kernels as K
from sketchrl.worlds.craft.render import craft_ansi, craft_rgb
from sketchrl.worlds.craft.tables import ACTION_NAMES, MOVES, USE, CraftTables, load_craft_tables


class CraftWorld(World):
    """``num_envs`` copies of the crafting world."""

    name = "craft"
    action_names = ACTION_NAMES
    feature_low = 0.0

    def __init__(self, spec: WorldSpec, num_envs: int):
        super().__init__(spec, num_envs)
        self.tables: CraftTables = load_craft_tables(spec)
        t = self.tables
        n, s = self.num_envs, t.num_slots
        self.num_slots = s
        self.feature_size = K.feature_size(t.windows, s)
        self.max_active = K.max_active(t.windows, s, t.width, t.height)
        self.grid = np.zeros((n, t.width, t.height), np.int8)
        self.px = np.zeros(n, np.int32)
        self.py = np.zeros(n, np.int32)
        self.facing = np.zeros(n, np.int32)
        self.inventory = np.zeros((n, s), np.int32)
        self._reward = np.zeros(n, np.float32)
        self._terminated = np.zeros(n, bool)
        self._goal = np.zeros(n, bool)
        self._all_rows = np.arange(n, dtype=np.int64)
        self._layout = K.build_layout(t.windows, t.width, t.height, t.border, s)
        self._pooled = np.zeros((n, K.pooled_words(t.windows, s)), np.uint64)
        # non-empty interior cells of each copy (kept up to date by reset and step)
        self._objx = np.zeros((n, (t.width - 2) * (t.height - 2)), np.int8)
        self._objy = np.zeros_like(self._objx)
        self._nobj = np.zeros(n, np.int32)
        # per-copy version, bumped when the grid or inventory changes
        self._ver = np.zeros(n, np.int64)
        # per-copy cache of the sparse features, keyed by (px, py, facing, ver)
        k = self.max_active
        self._c_idx = np.zeros((n, k), np.int32)
        self._c_val = np.zeros((n, k), np.float32)
        self._c_n = np.zeros(n, np.int32)
        self._c_key = np.full((n, 4), -1, np.int64)
        self._c_stamp = np.zeros(n, np.int64)
        # what was written into the tracked dense buffer, per copy, and for which state
        self._d_idx = np.zeros((n, K.dense_list_size(t.windows, s, t.width, t.height)), np.int32)
        self._d_n = np.zeros(n, np.int32)
        self._d_key = np.full((n, 4), -1, np.int64)
        self._d_scratch = np.zeros_like(self._d_idx)
        self._tracked: np.ndarray | None = None
        # inventory counts never exceed the primitives picked up (recipes use >= 1 input per output)
        self.feature_high = float(max(1, (t.width - 2) * (t.height - 2)))
        self._rules = K.Rules(**t.kernel_arrays(), task_treasure=t.task_treasure, border=t.border,
                              start_facing=t.start_facing, treasure_row=t.treasure_row)
        self._state = K.CraftState(self.grid, self.px, self.py, self.facing, self.inventory, self._ver,
                                   self._objx, self._objy, self._nobj)
        self._dense = K.DenseCache(self._d_idx, self._d_n, self._d_key)
        self._scratch = K.DenseCache(self._d_scratch, self._d_n, self._d_key)
        self._sparse = K.SparseCache(self._pooled, self._c_idx, self._c_val, self._c_n, self._c_key, self._c_stamp)
        # the reset kernel takes plain tuples, the per-step ones the fields splatted (see kernels)
        self._reset_args = (tuple(self._state), tuple(self._rules))
        self._step_args = (*self._state, *self._rules[:10])
        self._dense_args = (*self._state, *self._layout, *self._dense)
        self._scratch_args = (*self._state, *self._layout, *self._scratch)
        self._active_args = (*self._state, *self._layout, *self._sparse)

    # --- simulation -----------------------------------------------------
    def reset(self, mask: np.ndarray, tasks: np.ndarray, states: np.ndarray) -> None:
        K.reset_kernel.serial(mask, tasks, states, *self._reset_args)

    def step(self, actions: np.ndarray, acting: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(actions, np.ndarray) or actions.dtype.kind not in "iu":
            actions = np.asarray(actions)
            if actions.dtype.kind not in "iu":
                raise ValueError(f"craft actions must be integers, got dtype {actions.dtype}")
        if actions.shape != (self.num_envs,) or acting.shape != (self.num_envs,):
            raise ValueError(f"expected actions and acting of shape ({self.num_envs},), "
                             f"got {actions.shape} and {acting.shape}")
        bad = K.step_kernel.serial(actions, acting, *self._step_args)
        if bad:
            wrong = actions[acting & ((actions < 0) | (actions > USE))]
            names = ", ".join(f"{i}={a}" for i, a in enumerate(ACTION_NAMES))
            raise ValueError(f"craft action {int(wrong[0])} out of range [0, {USE}] ({names}); "
                             f"{bad} copies had an invalid action")
        return self._reward, self._terminated

    def goal_reached(self, tasks: np.ndarray) -> np.ndarray:
        K.goal_kernel.serial(tasks, self.inventory, self.tables.task_goal, self._goal)
        return self._goal

    # --- features ---------------------------------------------------------
    def _rows(self, rows: np.ndarray | None, out_rows: int, what: str) -> np.ndarray:
        if rows is None:
            rows = self._all_rows
        else:
            rows = self.checked_rows(rows)
            if rows.size >= K.PARALLEL_MIN and np.unique(rows).size != rows.size:
                raise ValueError("rows must be distinct (copies are written in parallel)")
        if out_rows != rows.shape[0]:
            raise ValueError(f"{what} has {out_rows} rows for {rows.shape[0]} copies")
        return rows

    def write_features(self, out: np.ndarray, rows: np.ndarray | None = None) -> None:
        if out.ndim != 2 or out.shape[1] != self.feature_size:
            raise ValueError(f"out must have shape (rows, {self.feature_size}), got {out.shape}")
        tracked = rows is None
        rows = self._rows(rows, out.shape[0], "out")
        if tracked:
            mode = K.UPDATE_TRACKED if out is self._tracked else K.START_TRACKING
            self._tracked = out
            args = self._dense_args
        else:
            mode = K.ANY_BUFFER
            args = self._scratch_args
            if out is self._tracked:
                self._tracked = None
        K.dense_kernel.on(rows.shape[0])(out, rows, mode, *args)

    def refresh(self, rows: np.ndarray | None = None) -> None:
        """Call after editing the state arrays (``grid``, ``inventory``...) by hand.

        Rebuilds the object lists and drops cached features of those copies.
        """
        mask = np.ones(self.num_envs, bool) if rows is None else np.isin(np.arange(self.num_envs), rows)
        K.objects_kernel.serial(mask, self.grid, self._objx, self._objy, self._nobj)
        self._c_key[mask] = -1
        self._d_key[mask] = -1
        self._tracked = None

    def forget_feature_buffer(self) -> None:
        """The next :meth:`write_features` rewrites its buffer in full."""
        self._tracked = None

    def write_active(self, indices: np.ndarray, values: np.ndarray, counts: np.ndarray,
                     rows: np.ndarray | None = None) -> None:
        m = indices.shape[0]
        if (indices.shape != (m, self.max_active) or values.shape != indices.shape or counts.shape != (m,)
                or indices.dtype != np.int32 or values.dtype != np.float32 or counts.dtype != np.int32):
            raise ValueError(
                f"write_active needs indices int32 (M, {self.max_active}), values float32 of the same shape "
                f"and counts int32 (M,); got {indices.dtype} {indices.shape}, {values.dtype} {values.shape}, "
                f"{counts.dtype} {counts.shape}")
        rows = self._rows(rows, m, "indices")
        K.active_kernel.on(rows.shape[0])(indices, values, counts, rows, *self._active_args)

    # --- helpers for solvers, tests and rendering -------------------------
    def faced_cell(self, i: int) -> tuple[int, int]:
        dx, dy = MOVES[int(self.facing[i])]
        return int(self.px[i]) + dx, int(self.py[i]) + dy

    def inventory_of(self, i: int) -> dict[str, int]:
        """Non-zero inventory counts of copy ``i`` by kind name."""
        return {self.tables.kind_names[k]: int(c) for k, c in enumerate(self.inventory[i]) if c}

    # --- rendering ----------------------------------------------------------
    def render_ansi(self, i: int) -> str:
        return craft_ansi(self, i)

    def render_rgb(self, i: int) -> np.ndarray:
        return craft_rgb(self, i)
