"""The maze world's numba kernels (reset, step, features, goal test) and cell codes.

Kernel state is two structures: :class:`MazeLayout` (per-task walks and the
maze parameters of the world file, fixed) and :class:`MazeState` (the
per-copy boards, updated in place). The reset kernel takes both as tuples
(``tuple(named)``) and unpacks them in field order. The per-step kernels
(step, features) take just the state arrays they read, as separate
arguments (:data:`STEP_FIELDS`, :data:`FEATURE_FIELDS`): numba's dispatcher
types a tuple argument element by element on every call, at about twice
the cost of the same arrays passed separately, which shows at small batches. The arrays of a
``MazeState`` are the world's own attributes (``world.pos`` etc.), so the
kernels and the Python inspection methods see the same data.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from sketchrl import rng

#: cell codes of :meth:`MazeWorld.board`
FLOOR, WALL, LOCKED_DOOR, OPEN_DOOR = 0, 1, 2, 3


class MazeLayout(NamedTuple):
    """What the reset kernel reads besides the state: walks (rooms) and the ``[maze]`` parameters."""

    walk_dx: np.ndarray  # (T, L) int64: step k of task t's walk
    walk_dy: np.ndarray
    walk_len: np.ndarray  # (T,) int64
    bbox: np.ndarray  # (T, 4) int64: min x, max x, min y, max y of the walk (rooms)
    extra_dx: np.ndarray  # (E,) int64: directions of extra doors
    extra_dy: np.ndarray
    room_size: int
    extra_rooms_max: int
    extra_door_tries: int
    key_probability: float
    extra_door_key_probability: float
    key_offset_min: int
    key_offset_max: int
    #: extra_door_rooms "has-all-neighbours": the room of an extra door is drawn first, from the rooms
    #: with these margins (rooms kept free on the low / high side of each axis), then its direction
    extra_rooms_all: bool
    extra_margin_lo_x: int
    extra_margin_hi_x: int
    extra_margin_lo_y: int
    extra_margin_hi_y: int
    #: shared_key_cell "last": a key dropped on a cell holding another key replaces it (that door opens)
    key_replaces: bool


class MazeState(NamedTuple):
    """The boards of N copies; D = room for the doors (and keys) of the largest maze."""

    rooms: np.ndarray  # (N, 2) rooms_x, rooms_y
    start_room: np.ndarray  # (N, 2)
    goal_room: np.ndarray  # (N, 2)
    pos: np.ndarray  # (N, 2) agent cell
    n_doors: np.ndarray  # (N,)
    door_x: np.ndarray  # (N, D)
    door_y: np.ndarray  # (N, D)
    door_rooms: np.ndarray  # (N, D, 4) the two rooms a door joins
    door_locked: np.ndarray  # (N, D) bool
    n_keys: np.ndarray  # (N,)
    key_x: np.ndarray  # (N, D)
    key_y: np.ndarray  # (N, D)
    key_door: np.ndarray  # (N, D) door index a key opens
    key_alive: np.ndarray  # (N, D) bool, False once picked up


#: the MazeState fields the step and feature kernels read, in their argument order
STEP_FIELDS = ("pos", "n_doors", "door_x", "door_y", "door_locked", "n_keys", "key_x", "key_y", "key_door",
               "key_alive")
FEATURE_FIELDS = ("pos", "n_doors", "door_x", "door_y", "door_rooms", "door_locked", "n_keys", "key_x", "key_y",
                  "key_alive")


@nb.njit(cache=True, inline="always")
def _door_cell(size, rx, ry, dx, dy):
    """The mid-wall cell between room (rx, ry) and room (rx + dx, ry + dy)."""
    c = size // 2
    x = size * rx + c if dx == 0 else size * (rx + (1 if dx > 0 else 0))
    y = size * ry + c if dy == 0 else size * (ry + (1 if dy > 0 else 0))
    return x, y


@nb.njit(cache=True, inline="always")
def _add_door(i, states, size, rx, ry, dx, dy, key_p, key_lo, key_hi, key_replaces, s):
    (_, _, _, _, n_doors, door_x, door_y, door_rooms, door_locked, n_keys, key_x, key_y, key_door,
     key_alive) = s
    x, y = _door_cell(size, rx, ry, dx, dy)
    for d in range(n_doors[i]):
        if door_x[i, d] == x and door_y[i, d] == y:
            return
    d = n_doors[i]
    door_x[i, d] = x
    door_y[i, d] = y
    door_rooms[i, d, 0] = rx
    door_rooms[i, d, 1] = ry
    door_rooms[i, d, 2] = rx + dx
    door_rooms[i, d, 3] = ry + dy
    door_locked[i, d] = False
    n_doors[i] = d + 1
    if rng.next_float(states, i) < key_p:
        c = size // 2
        k = n_keys[i]
        key_x[i, k] = size * rx + c + key_lo + rng.next_int(states, i, key_hi - key_lo + 1)
        key_y[i, k] = size * ry + c + key_lo + rng.next_int(states, i, key_hi - key_lo + 1)
        if key_replaces:
            for j in range(k):
                if key_alive[i, j] and key_x[i, j] == key_x[i, k] and key_y[i, j] == key_y[i, k]:
                    key_alive[i, j] = False
                    door_locked[i, key_door[i, j]] = False
        key_door[i, k] = d
        key_alive[i, k] = True
        door_locked[i, d] = True
        n_keys[i] = k + 1


@nb.njit(cache=True, nogil=True)
def reset_kernel(mask, tasks, states, layout, s):
    """Build the mazes of the copies in ``mask`` for their ``tasks`` (a MazeLayout, a MazeState)."""
    (walk_dx, walk_dy, walk_len, bbox, extra_dx, extra_dy, size, extra_max, extra_tries, key_p, extra_key_p,
     key_lo, key_hi, rooms_all, lo_x, hi_x, lo_y, hi_y, key_replaces) = layout
    rooms, start, goal, pos, n_doors, _, _, _, _, n_keys, _, _, _, key_alive = s
    for i in range(mask.shape[0]):
        if not mask[i]:
            continue
        t = tasks[i]
        ex_left = rng.next_int(states, i, extra_max + 1)
        ex_right = rng.next_int(states, i, extra_max + 1)
        ex_down = rng.next_int(states, i, extra_max + 1)
        ex_up = rng.next_int(states, i, extra_max + 1)
        rooms_x = bbox[t, 1] - bbox[t, 0] + 1 + ex_left + ex_right
        rooms_y = bbox[t, 3] - bbox[t, 2] + 1 + ex_down + ex_up
        rooms[i, 0] = rooms_x
        rooms[i, 1] = rooms_y
        rx = ex_left - bbox[t, 0]
        ry = ex_down - bbox[t, 2]
        start[i, 0] = rx
        start[i, 1] = ry
        n_doors[i] = 0
        n_keys[i] = 0
        for k in range(walk_len[t]):
            dx = walk_dx[t, k]
            dy = walk_dy[t, k]
            _add_door(i, states, size, rx, ry, dx, dy, key_p, key_lo, key_hi, key_replaces, s)
            rx += dx
            ry += dy
        goal[i, 0] = rx
        goal[i, 1] = ry
        if rooms_x > 1 and rooms_y > 1:
            for _ in range(extra_tries * min(rooms_x, rooms_y)):
                if rooms_all:
                    free_x = rooms_x - lo_x - hi_x
                    free_y = rooms_y - lo_y - hi_y
                    if free_x <= 0 or free_y <= 0:
                        continue
                    px = lo_x + rng.next_int(states, i, free_x)
                    py = lo_y + rng.next_int(states, i, free_y)
                    e = rng.next_int(states, i, extra_dx.shape[0])
                    dx = extra_dx[e]
                    dy = extra_dy[e]
                else:
                    e = rng.next_int(states, i, extra_dx.shape[0])
                    dx = extra_dx[e]
                    dy = extra_dy[e]
                    px = max(0, -dx) + rng.next_int(states, i, rooms_x - abs(dx))
                    py = max(0, -dy) + rng.next_int(states, i, rooms_y - abs(dy))
                _add_door(i, states, size, px, py, dx, dy, extra_key_p, key_lo, key_hi, key_replaces, s)
        for k in range(n_keys[i], key_alive.shape[1]):
            key_alive[i, k] = False
        pos[i, 0] = size * start[i, 0] + size // 2
        pos[i, 1] = size * start[i, 1] + size // 2


@nb.njit(cache=True, nogil=True)
def step_kernel(actions, acting, use, move_dx, move_dy, size, pos, n_doors, door_x, door_y, door_locked,
                n_keys, key_x, key_y, key_door, key_alive):
    """Apply the actions of the ``acting`` copies; returns how many were out of range (those do nothing).

    The state arguments are the :data:`STEP_FIELDS` of a :class:`MazeState`.
    """
    bad = 0
    for i in range(actions.shape[0]):
        if not acting[i]:
            continue
        a = actions[i]
        if a < 0 or a > use:
            bad += 1
            continue
        x = pos[i, 0]
        y = pos[i, 1]
        if a == use:
            for k in range(n_keys[i]):
                if key_alive[i, k] and key_x[i, k] == x and key_y[i, k] == y:
                    key_alive[i, k] = False
                    door_locked[i, key_door[i, k]] = False
        elif a < move_dx.shape[0]:
            nx = x + move_dx[a]
            ny = y + move_dy[a]
            if nx % size == 0 or ny % size == 0:
                passable = False
                for d in range(n_doors[i]):
                    if door_x[i, d] == nx and door_y[i, d] == ny:
                        passable = not door_locked[i, d]
                        break
                if not passable:
                    continue
            pos[i, 0] = nx
            pos[i, 1] = ny
    return bad


@nb.njit(cache=True, inline="always")
def _sense(out, j, group, x, y, ox, oy, radius):
    d = np.sqrt(float((ox - x) * (ox - x) + (oy - y) * (oy - y)))
    s = (radius - d) / radius
    if s <= 0.0:
        return
    if ox <= x:
        out[j, group] += s
    if ox >= x:
        out[j, group + 1] += s
    if oy <= y:
        out[j, group + 2] += s
    if oy >= y:
        out[j, group + 3] += s


@nb.njit(cache=True, nogil=True)
def features_kernel(out, rows, size, radius, doorway_door_only, pos, n_doors, door_x, door_y, door_rooms,
                    door_locked, n_keys, key_x, key_y, key_alive):
    """The 12 sensor features of copies ``rows`` into ``out`` (see the world module's docstring).

    ``doorway_door_only``: an agent standing in a doorway senses that door alone (no other
    door, no key), as in the authors' light world; otherwise it senses its room's objects.
    The state arguments are the :data:`FEATURE_FIELDS` of a :class:`MazeState`.
    """
    for j in range(rows.shape[0]):
        i = rows[j]
        for f in range(out.shape[1]):
            out[j, f] = 0.0
        x = pos[i, 0]
        y = pos[i, 1]
        rx = x // size
        ry = y // size
        in_doorway = doorway_door_only and (x % size == 0 or y % size == 0)
        for d in range(n_doors[i]):
            if in_doorway:
                seen = door_x[i, d] == x and door_y[i, d] == y
            else:
                seen = ((door_rooms[i, d, 0] == rx and door_rooms[i, d, 1] == ry)
                        or (door_rooms[i, d, 2] == rx and door_rooms[i, d, 3] == ry))
            if seen:
                _sense(out, j, 0 if door_locked[i, d] else 4, x, y, door_x[i, d], door_y[i, d], radius)
        if in_doorway:
            continue
        for k in range(n_keys[i]):
            if key_alive[i, k] and key_x[i, k] // size == rx and key_y[i, k] // size == ry:
                _sense(out, j, 8, x, y, key_x[i, k], key_y[i, k], radius)


@nb.njit(cache=True, nogil=True)
def in_goal_kernel(size, pos, goal, out):
    """out[i]: whether copy i stands in its goal room."""
    for i in range(pos.shape[0]):
        x = pos[i, 0] - size * goal[i, 0]
        y = pos[i, 1] - size * goal[i, 1]
        out[i] = 0 <= x < size and 0 <= y < size
