"""Numba kernels of the crafting world: reset, step, goal test and features.

Every kernel loops over copies with ``prange`` and writes into buffers the
caller owns; none allocates per call. The tables they interpret come from
:meth:`sketchrl.worlds.craft.tables.CraftTables.kernel_arrays`.

Feature layout (``S`` = number of kind slots, 21 for the built-in file;
``W`` x ``H`` grid indexed ``[x, y]``; the agent at ``(px, py)``; ``v``,
``w``, ``p`` = ``[features] view``, ``window``, ``pool`` of the world file,
5, 25 and 5 in the built-in file; ``B = w / p`` blocks per side):

* ``[0, v² S)``: the ``v`` x ``v`` window, cell ``(wx, wy)`` (``0 <= wx, wy < v``)
  shows grid cell ``(px - v//2 + wx, py - v//2 + wy)`` (the agent at the centre),
  one-hot at ``(wx * v + wy) * S + kind``; empty cells and cells outside the
  grid are all zero;
* ``[v² S, v² S + B² S)``: the ``w`` x ``w`` window with the agent at its centre,
  max-pooled in ``p`` x ``p`` blocks: block ``(bx, by)`` covers window cells
  ``p bx .. p bx + p - 1`` by ``p by .. p by + p - 1`` (grid ``x = px - w//2 + wx``)
  and sets ``v² S + (bx * B + by) * S + kind`` to 1 when any of its cells holds ``kind``;
* then the inventory, raw counts per slot (``S``);
* then the facing one-hot (DOWN, UP, LEFT, RIGHT);
* last, a constant: 1.0, or the world file's ``[features] constant`` (the authors' world: 0).

Kernel arguments are named tuples of arrays: :class:`CraftState` (the
copies), :class:`Rules` (the world file's rules), :class:`Layout` (where
features go) and the feature caches :class:`DenseCache` / :class:`SparseCache`.
The reset kernel takes its two as tuples (``tuple(named)``) and unpacks them
in field order before its loop. The per-step kernels (step, dense and sparse
features) take them splatted (``*state, *layout, *cache``) instead: numba's
dispatcher types a tuple argument at ~0.1 us per element on every call,
about twice the cost of the same arrays as separate arguments, which doubled
the cost of a step of one copy; the NamedTuples still fix the order in one
place. (Arrays reached through a tuple inside a ``prange`` loop were also not
written back by numba's parfor lowering, so nothing in a loop reads a tuple.)
"""

from __future__ import annotations

import types
from typing import NamedTuple

import numba as nb
import numpy as np
from numba.cpython.unsafe.numbers import trailing_zeros

from sketchrl import rng
from sketchrl.worlds.craft.tables import MOVES, USE, FeatureWindows

#: batches smaller than this run on one thread (waking threads costs more than it saves).
#: Only the feature kernels use threads at all: per copy, a step costs ~10 ns and a
#: reset ~0.3 us against ~250 ns of features, and every parallel call waits for all
#: threads to be scheduled, which on a loaded machine costs milliseconds.
PARALLEL_MIN = 128

_DX = np.array([dx for dx, _ in MOVES], np.int32)
_DY = np.array([dy for _, dy in MOVES], np.int32)


class CraftState(NamedTuple):
    """The state of N copies (the world's own arrays, updated in place by the kernels)."""

    grid: np.ndarray  # (N, W, H) int8 kind slots
    px: np.ndarray  # (N,) int32
    py: np.ndarray  # (N,) int32
    facing: np.ndarray  # (N,) int32
    inv: np.ndarray  # (N, S) int32
    ver: np.ndarray  # (N,) int64, bumped when the grid or inventory changes
    objx: np.ndarray  # (N, interior cells) int8: the non-empty interior cells
    objy: np.ndarray
    nobj: np.ndarray  # (N,) int32


class Rules(NamedTuple):
    """The world file's rules as integer tables (:meth:`CraftTables.kernel_arrays` and scalars)."""

    is_primitive: np.ndarray
    station_recipes: np.ndarray
    station_nrec: np.ndarray
    rec_output: np.ndarray
    rec_nin: np.ndarray
    rec_in_kind: np.ndarray
    rec_in_count: np.ndarray
    clear_tools: np.ndarray
    tool_consumed: np.ndarray
    #: ``[rules] station_use = "in-turn"``: a USE applies a station's recipes one after another, each to the
    #: inventory the one before left (the authors' world), not each to what was held before the USE
    station_in_turn: bool
    treasure_surround: np.ndarray
    place_kind: np.ndarray
    place_count: np.ndarray
    task_treasure: np.ndarray
    border: int
    start_facing: int
    treasure_row: int


class Layout(NamedTuple):
    """Per agent position, where each feature goes (built once by :func:`build_layout`)."""

    woff: np.ndarray  # (W*H, view*view) flat grid index of the m-th in-grid window cell
    wfeat: np.ndarray  # (W*H, view*view) its first feature index
    wcount: np.ndarray  # (W*H,) in-grid window cells
    pbase: np.ndarray  # (W*H, W*H) first feature index of the pooled block holding a cell
    bwords: np.ndarray  # (W, H, words) uint64 pooled bits of the border ring
    blist: np.ndarray  # (W, H, blocks^2) pooled feature indices the border ring sets
    bcount: np.ndarray  # (W, H)
    pooled_base: int  # first pooled feature
    inventory_base: int  # first inventory feature (facing follows at + S, the constant at + S + 4)
    constant: float  # the last feature's value (``[features] constant``)


class DenseCache(NamedTuple):
    """What :func:`dense_kernel` wrote into the tracked buffer, per copy, and for which state key."""

    idx: np.ndarray  # (N, list size) int32
    n: np.ndarray  # (N,) int32
    key: np.ndarray  # (N, 4) int64: px, py, facing, ver


class SparseCache(NamedTuple):
    """Per copy, the sorted sparse features and the state key they are for."""

    pooled: np.ndarray  # (N, words) uint64 scratch bitsets
    idx: np.ndarray  # (N, max_active) int32
    val: np.ndarray  # (N, max_active) float32
    n: np.ndarray  # (N,) int32
    key: np.ndarray  # (N, 4) int64: px, py, facing, ver
    stamp: np.ndarray  # (N,) int64: counts changes


# How dense_kernel treats its ``out`` buffer (plain ints: an IntEnum argument costs ~15 us per call
# in numba's dispatcher):
#: any buffer: rows are cleared, then written
ANY_BUFFER = 0
#: ``out`` becomes the tracked buffer (rows = all): cleared, written and remembered
START_TRACKING = 1
#: ``out`` is the tracked buffer, unchanged since the last call: only changes are written
UPDATE_TRACKED = 2


class batched:  # noqa: N801 (used as a decorator)
    """A kernel compiled twice: ``prange`` over copies on all threads, and on one thread.

    ``kernel.on(n)`` picks the variant for a batch of ``n`` copies.
    """

    def __init__(self, func):
        self.parallel = nb.njit(cache=True, nogil=True, parallel=True)(func)
        serial = types.FunctionType(func.__code__, func.__globals__, func.__name__ + "_serial",
                                    func.__defaults__, func.__closure__)
        serial.__qualname__ = func.__qualname__ + "_serial"
        serial.__doc__ = func.__doc__
        self.serial = nb.njit(cache=True, nogil=True)(serial)
        self.__doc__ = func.__doc__

    def on(self, n: int):
        return self.parallel if n >= PARALLEL_MIN else self.serial


def pooled_base(w: FeatureWindows, num_slots: int) -> int:
    """Index of the first pooled feature (after the one-hot window)."""
    return w.view * w.view * num_slots


def inventory_base(w: FeatureWindows, num_slots: int) -> int:
    """Index of the first inventory feature (after the pooled blocks)."""
    return pooled_base(w, num_slots) + w.blocks * w.blocks * num_slots


def feature_size(w: FeatureWindows, num_slots: int) -> int:
    """Window, pooled blocks, inventory, facing (4) and the constant."""
    return inventory_base(w, num_slots) + num_slots + len(MOVES) + 1


def dense_list_size(w: FeatureWindows, num_slots: int, width: int, height: int) -> int:
    """Upper bound on the entries :func:`dense_kernel` lists per copy (pooled ones may repeat)."""
    return w.view * w.view + w.blocks * w.blocks + (width - 2) * (height - 2) + (num_slots - 1) + 2


def max_active(w: FeatureWindows, num_slots: int, width: int, height: int) -> int:
    """Upper bound on nonzero features: window cells + pooled (block, kind) pairs + inventory + 2."""
    pooled = min(w.blocks * w.blocks * (num_slots - 1), width * height)
    return w.view * w.view + pooled + (num_slots - 1) + 2


def pooled_words(w: FeatureWindows, num_slots: int) -> int:
    """64-bit words holding one bit per pooled feature."""
    return (w.blocks * w.blocks * num_slots + 63) // 64


def build_layout(w: FeatureWindows, width: int, height: int, border: int, num_slots: int) -> Layout:
    """The feature-placement tables of a ``width`` x ``height`` grid."""
    woff, wfeat, wcount = window_table(w, width, height, num_slots)
    blist, bcount = border_lists(w, width, height, border, num_slots)
    return Layout(woff, wfeat, wcount, pooled_table(w, width, height, num_slots),
                  border_words(w, width, height, border, num_slots), blist, bcount,
                  pooled_base(w, num_slots), inventory_base(w, num_slots), float(w.constant))


def border_words(w: FeatureWindows, width: int, height: int, border: int, num_slots: int) -> np.ndarray:
    """(W, H, words) uint64: per agent position, the pooled bits (bit = block * S + kind) of the border ring."""
    masks = border_masks(w, width, height, border)
    words = np.zeros((width, height, pooled_words(w, num_slots)), np.uint64)
    for px in range(width):
        for py in range(height):
            for b in range(w.blocks * w.blocks):
                if masks[px, py, b]:
                    bit = b * num_slots + border
                    words[px, py, bit >> 6] |= np.uint64(1) << np.uint64(bit & 63)
    return words


def window_table(w: FeatureWindows, width: int, height: int,
                 num_slots: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per agent position ``p = x * H + y``: the one-hot window's in-grid cells.

    ``(offsets, bases, counts)``: ``offsets[p, m]`` is the flat grid index
    ``x * H + y`` of the m-th in-grid window cell (window order) and
    ``bases[p, m]`` its first feature index ``(wx * view + wy) * S``.
    """
    view = w.view
    offsets = np.zeros((width * height, view * view), np.int32)
    bases = np.zeros_like(offsets)
    counts = np.zeros(width * height, np.int32)
    h = view // 2
    for px in range(width):
        for py in range(height):
            p, m = px * height + py, 0
            for wx in range(view):
                for wy in range(view):
                    x, y = px - h + wx, py - h + wy
                    if 0 <= x < width and 0 <= y < height:
                        offsets[p, m] = x * height + y
                        bases[p, m] = (wx * view + wy) * num_slots
                        m += 1
            counts[p] = m
    return offsets, bases, counts


def pooled_table(w: FeatureWindows, width: int, height: int, num_slots: int) -> np.ndarray:
    """(W * H, W * H) int32: for agent position p and grid cell c, the first feature
    index of the pooled block holding c: ``pooled_base + block * S``."""
    out = np.zeros((width * height, width * height), np.int32)
    half = w.window // 2
    base = pooled_base(w, num_slots)
    for px in range(width):
        for py in range(height):
            for x in range(width):
                for y in range(height):
                    block = ((x - px + half) // w.pool) * w.blocks + (y - py + half) // w.pool
                    out[px * height + py, x * height + y] = base + block * num_slots
    return out


def border_lists(w: FeatureWindows, width: int, height: int, border: int,
                 num_slots: int) -> tuple[np.ndarray, np.ndarray]:
    """Per agent position, the pooled feature indices the border ring sets: (W, H, blocks^2) and counts (W, H)."""
    nb2 = w.blocks * w.blocks
    masks = border_masks(w, width, height, border)
    lists = np.zeros((width, height, nb2), np.int32)
    counts = np.zeros((width, height), np.int32)
    base = pooled_base(w, num_slots)
    for px in range(width):
        for py in range(height):
            blocks = [b for b in range(nb2) if masks[px, py, b]]
            lists[px, py, : len(blocks)] = [base + b * num_slots + border for b in blocks]
            counts[px, py] = len(blocks)
    return lists, counts


def border_masks(w: FeatureWindows, width: int, height: int, border: int) -> np.ndarray:
    """(W, H, blocks^2) int64: the pooled kind bits the border ring sets, per agent position."""
    out = np.zeros((width, height, w.blocks * w.blocks), np.int64)
    ring = [(x, y) for x in range(width) for y in range(height)
            if x in (0, width - 1) or y in (0, height - 1)]
    half = w.window // 2
    for px in range(width):
        for py in range(height):
            for x, y in ring:
                wx, wy = x - px + half, y - py + half
                if 0 <= wx < w.window and 0 <= wy < w.window:
                    out[px, py, (wx // w.pool) * w.blocks + wy // w.pool] |= np.int64(1) << np.int64(border)
    return out


@nb.njit(cache=True, inline="always")
def _random_free(states, i, g, width, height):
    while True:
        x = 1 + rng.next_int(states, i, width - 2)
        y = 1 + rng.next_int(states, i, height - 2)
        if g[x, y] == 0:
            return x, y


@batched
def reset_kernel(mask, tasks, states, st, rules):
    """Regenerate the copies in ``mask`` for ``tasks`` (a :class:`CraftState`, the :class:`Rules`)."""
    grid, px, py, facing, inv, ver, objx, objy, nobj = st
    (is_primitive, station_recipes, station_nrec, rec_output, rec_nin, rec_in_kind, rec_in_count, clear_tools,
     tool_consumed, _, treasure_surround, place_kind, place_count, task_treasure, border, start_facing,
     treasure_row) = rules
    n, width, height = grid.shape
    for i in nb.prange(n):
        if not mask[i]:
            continue
        g = grid[i]
        for x in range(width):
            for y in range(height):
                g[x, y] = 0
        for x in range(width):
            g[x, 0] = border
            g[x, height - 1] = border
        for y in range(height):
            g[0, y] = border
            g[width - 1, y] = border
        for k in range(inv.shape[1]):
            inv[i, k] = 0
        m = 0  # the object list is built as cells are filled
        treasure = task_treasure[tasks[i]]
        if treasure > 0:
            tx = 1 + rng.next_int(states, i, width - 2)
            ty = treasure_row
            g[tx, ty] = treasure
            objx[i, m] = tx
            objy[i, m] = ty
            m += 1
            surround = treasure_surround[treasure]
            for dx in range(-1, 2):
                for dy in range(-1, 2):
                    if g[tx + dx, ty + dy] == 0:
                        g[tx + dx, ty + dy] = surround
                        objx[i, m] = tx + dx
                        objy[i, m] = ty + dy
                        m += 1
        for p in range(place_kind.shape[0]):
            for _ in range(place_count[p]):
                x, y = _random_free(states, i, g, width, height)
                g[x, y] = place_kind[p]
                objx[i, m] = x
                objy[i, m] = y
                m += 1
        nobj[i] = m
        x, y = _random_free(states, i, g, width, height)
        px[i] = x
        py[i] = y
        facing[i] = start_facing
        ver[i] += 1


@nb.njit(cache=True, inline="always")
def _list_objects(i, grid, objx, objy, nobj):
    """List copy i's non-empty interior cells (what the pooled features scan)."""
    _, width, height = grid.shape
    m = 0
    for x in range(1, width - 1):
        for y in range(1, height - 1):
            if grid[i, x, y] != 0:
                objx[i, m] = x
                objy[i, m] = y
                m += 1
    nobj[i] = m


@batched
def objects_kernel(mask, grid, objx, objy, nobj):
    """Rebuild the object lists where ``mask`` (after the grid was edited by hand)."""
    for i in nb.prange(grid.shape[0]):
        if mask[i]:
            _list_objects(i, grid, objx, objy, nobj)


@nb.njit(cache=True, inline="always")
def _empty_cell(i, x, y, grid, objx, objy, nobj):
    grid[i, x, y] = 0
    last = nobj[i] - 1
    for j in range(last + 1):
        if objx[i, j] == x and objy[i, j] == y:
            objx[i, j] = objx[i, last]
            objy[i, j] = objy[i, last]
            nobj[i] = last
            break


@batched
def step_kernel(actions, acting, grid, px, py, facing, inv, ver, objx, objy, nobj, is_primitive, station_recipes,
                station_nrec, rec_output, rec_nin, rec_in_kind, rec_in_count, clear_tools, tool_consumed,
                station_in_turn):
    """Apply actions where ``acting``; returns the number of acting copies with an invalid action.

    ``ver[i]`` is bumped whenever copy i's grid or inventory changes (cached features go stale).
    Actions ``0 .. USE - 1`` are the moves, ``USE`` acts on the faced cell. Arguments: a
    :class:`CraftState` and the first ten fields of :class:`Rules`, splatted.
    """
    n, width, height = grid.shape
    bad = 0
    for i in nb.prange(n):
        if not acting[i]:
            continue
        a = actions[i]
        if a < 0 or a > USE:
            bad += 1
            continue
        if a < USE:
            facing[i] = a
            x = px[i] + _DX[a]
            y = py[i] + _DY[a]
            if 0 <= x < width and 0 <= y < height and grid[i, x, y] == 0:
                px[i] = x
                py[i] = y
            continue
        # USE on the faced cell
        f = facing[i]
        x = px[i] + _DX[f]
        y = py[i] + _DY[f]
        if not (0 <= x < width and 0 <= y < height):
            continue
        k = grid[i, x, y]
        if k == 0:
            continue
        if is_primitive[k]:
            inv[i, k] += 1
            _empty_cell(i, x, y, grid, objx, objy, nobj)
            ver[i] += 1
        elif station_nrec[k] > 0:
            # which recipes' inputs are held at the moment of USE (in turn: all, each checked when reached)
            ready = np.int64(0)
            for j in range(station_nrec[k]):
                if station_in_turn:
                    ready |= np.int64(1) << np.int64(j)
                    continue
                r = station_recipes[k, j]
                ok = True
                for m in range(rec_nin[r]):
                    if inv[i, rec_in_kind[r, m]] < rec_in_count[r, m]:
                        ok = False
                if ok:
                    ready |= np.int64(1) << np.int64(j)
            # apply them once each in file order (inputs still there: earlier ones may share)
            for j in range(station_nrec[k]):
                if not (ready >> np.int64(j)) & np.int64(1):
                    continue
                r = station_recipes[k, j]
                ok = True
                for m in range(rec_nin[r]):
                    if inv[i, rec_in_kind[r, m]] < rec_in_count[r, m]:
                        ok = False
                if ok:
                    for m in range(rec_nin[r]):
                        inv[i, rec_in_kind[r, m]] -= rec_in_count[r, m]
                    inv[i, rec_output[r]] += 1
                    ver[i] += 1
        else:
            for j in range(clear_tools.shape[1]):
                tool = clear_tools[k, j]
                if tool < 0:
                    break
                if inv[i, tool] > 0:
                    _empty_cell(i, x, y, grid, objx, objy, nobj)
                    ver[i] += 1
                    if tool_consumed[tool]:
                        inv[i, tool] -= 1
                    break
    return bad


@batched
def goal_kernel(tasks, inv, task_goal, out):
    for i in nb.prange(tasks.shape[0]):
        out[i] = inv[i, task_goal[tasks[i]]] > 0


@nb.njit(cache=True, inline="always")
def _emit(i, grid, gflat, px, py, facing, inv, woff, wfeat, wcount, pbase, bwords, pooled_base, inventory_base,
          constant, objx, objy, nobj, pooled, idx, val):
    """Write copy i's nonzero features (increasing index) into idx/val; return their number.

    Writes are branch-free where possible: an entry is always written at
    position ``n`` and ``n`` advances only when it is a real nonzero.
    """
    _, width, height = grid.shape
    s = inv.shape[1]
    x0 = px[i]
    y0 = py[i]
    n = 0
    # one-hot window: the in-grid cells of this position, from a table
    p = x0 * height + y0
    gi = gflat[i]
    for m in range(wcount[p]):
        k = gi[woff[p, m]]
        idx[n] = wfeat[p, m] + k
        val[n] = 1.0
        n += k != 0
    # the big window pooled in blocks, as a bitset with one bit per pooled
    # feature (bit = block * S + kind): the border ring's bits (precomputed per
    # agent position) OR one bit per object; then the set bits in increasing order
    base = pooled_base
    for q in range(pooled.shape[0]):
        pooled[q] = bwords[x0, y0, q]
    for j in range(nobj[i]):
        c = objx[i, j] * height + objy[i, j]
        bit = pbase[p, c] - base + gi[c]
        pooled[bit >> 6] |= np.uint64(1) << np.uint64(bit & 63)
    for q in range(pooled.shape[0]):
        m = pooled[q]
        while m != 0:
            idx[n] = base + q * 64 + np.int64(trailing_zeros(m))
            val[n] = 1.0
            n += 1
            m &= m - np.uint64(1)
    # inventory, facing, constant
    base = inventory_base
    for k in range(1, s):
        c = inv[i, k]
        idx[n] = base + k
        val[n] = c
        n += c != 0
    idx[n] = base + s + facing[i]
    val[n] = 1.0
    n += 1
    idx[n] = base + s + 4
    val[n] = constant
    n += 1
    return n


@nb.njit(cache=True, inline="always")
def _ensure(i, grid, gflat, px, py, facing, inv, ver, woff, wfeat, wcount, pbase, bwords, pooled_base,
            inventory_base, constant, objx, objy, nobj, pooled, c_idx, c_val, c_n, c_key, c_stamp):
    """Bring copy i's cached sparse features up to date; ``c_stamp[i]`` counts their changes.

    The cache is keyed by (px, py, facing, ver): a step that changes none of
    them (STOP, a blocked move in the same direction, a USE that does nothing)
    costs nothing, a turn only moves the facing entry.
    """
    if c_key[i, 0] == px[i] and c_key[i, 1] == py[i] and c_key[i, 3] == ver[i]:
        if c_key[i, 2] != facing[i]:
            s = inv.shape[1]
            c_idx[i, c_n[i] - 2] = inventory_base + s + facing[i]
            c_key[i, 2] = facing[i]
            c_stamp[i] += 1
        return
    old = c_n[i]
    n = _emit(i, grid, gflat, px, py, facing, inv, woff, wfeat, wcount, pbase, bwords, pooled_base, inventory_base,
              constant, objx, objy, nobj, pooled[i], c_idx[i], c_val[i])
    for m in range(n, max(old, n + 1)):
        c_idx[i, m] = 0
        c_val[i, m] = 0.0
    c_n[i] = n
    c_key[i, 0] = px[i]
    c_key[i, 1] = py[i]
    c_key[i, 2] = facing[i]
    c_key[i, 3] = ver[i]
    c_stamp[i] += 1


@batched
def dense_kernel(out, rows, mode, grid, px, py, facing, inv, ver, objx, objy, nobj, woff, wfeat, wcount, pbase,
                 bwords, blist, bcount, pooled_base, inventory_base, constant, d_idx, d_n, d_key):
    """Dense features of copies ``rows`` into ``out``, written straight into the rows.

    ``mode``: ANY_BUFFER: ``out`` is any buffer: rows are
    cleared, then written. START_TRACKING: ``out`` becomes the tracked buffer
    (rows = all): cleared, written, and the written entries remembered in
    ``d_idx``/``d_n`` with the state key (px, py, facing, ver) in
    ``d_key``. UPDATE_TRACKED: ``out`` is the tracked buffer, unchanged
    since: rows whose key did not change are skipped, a turn only moves the
    facing entry, others clear just the entries written last time and are
    written again. Arguments after ``mode``: a :class:`CraftState`, a
    :class:`Layout` and a :class:`DenseCache`, splatted.

    Unlike :func:`_emit` nothing is sorted here: pooled entries are written
    once per object (repeats are harmless), which avoids the branchy bit scan.
    """
    s = inv.shape[1]
    ncopies, width, height = grid.shape
    gflat = grid.reshape(ncopies, width * height)
    ibase = inventory_base
    fbase = ibase + s
    update = mode == UPDATE_TRACKED
    remember = mode != ANY_BUFFER
    for j in nb.prange(rows.shape[0]):
        i = rows[j]
        row = out[j]
        x0 = px[i]
        y0 = py[i]
        if update:
            if d_key[i, 0] == x0 and d_key[i, 1] == y0 and d_key[i, 3] == ver[i]:
                f = facing[i]
                if d_key[i, 2] != f:
                    row[fbase + d_key[i, 2]] = 0.0
                    row[fbase + f] = 1.0
                    d_idx[i, d_n[i] - 2] = fbase + f
                    d_key[i, 2] = f
                continue
            for m in range(d_n[i]):
                row[d_idx[i, m]] = 0.0
        else:
            row[:] = 0.0
        lst = d_idx[i]
        n = 0
        # one-hot window: the in-grid cells of this position, from a table
        p = x0 * height + y0
        gi = gflat[i]
        for m in range(wcount[p]):
            k = gi[woff[p, m]]
            lst[n] = wfeat[p, m] + k
            n += k != 0
        # pooled: the border's blocks, then one entry per object
        for m in range(bcount[x0, y0]):
            lst[n] = blist[x0, y0, m]
            n += 1
        for m in range(nobj[i]):
            c = objx[i, m] * height + objy[i, m]
            lst[n] = pbase[p, c] + gi[c]
            n += 1
        for m in range(n):
            row[lst[m]] = 1.0
        # inventory (raw counts), facing, constant
        for k in range(1, s):
            c = inv[i, k]
            lst[n] = ibase + k
            row[ibase + k] = c
            n += c != 0
        lst[n] = fbase + facing[i]
        row[fbase + facing[i]] = 1.0
        n += 1
        lst[n] = fbase + 4
        row[fbase + 4] = constant
        n += 1
        if remember:
            d_n[i] = n
            d_key[i, 0] = x0
            d_key[i, 1] = y0
            d_key[i, 2] = facing[i]
            d_key[i, 3] = ver[i]


@batched
def active_kernel(indices, vals, counts, rows, grid, px, py, facing, inv, ver, objx, objy, nobj, woff, wfeat, wcount,
                  pbase, bwords, blist, bcount, pooled_base, inventory_base, constant, pooled, c_idx, c_val, c_n, c_key,
                  c_stamp):
    """Sparse features of copies ``rows``: the cached lists, padding included.

    Arguments after ``rows``: a :class:`CraftState`, a :class:`Layout` and a :class:`SparseCache`, splatted.
    """
    ncopies, width, height = grid.shape
    gflat = grid.reshape(ncopies, width * height)
    for j in nb.prange(rows.shape[0]):
        i = rows[j]
        _ensure(i, grid, gflat, px, py, facing, inv, ver, woff, wfeat, wcount, pbase, bwords, pooled_base,
                inventory_base, constant, objx, objy, nobj, pooled, c_idx, c_val, c_n, c_key, c_stamp)
        counts[j] = c_n[i]
        for m in range(indices.shape[1]):
            indices[j, m] = c_idx[i, m]
            vals[j, m] = c_val[i, m]
