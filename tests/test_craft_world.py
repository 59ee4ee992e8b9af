"""The crafting world: USE and move semantics, features, generation, batching, seeds, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from sketchrl import rng
from sketchrl.env import make_sketch_env, make_world
from sketchrl.spec import UnknownTaskError, WorldFileError, builtin_world_path
from sketchrl.worlds.craft.world import CraftWorld

DOWN, UP, LEFT, RIGHT, USE, STOP = range(6)


def blank(n: int = 1, world_file: str | None = None) -> CraftWorld:
    """A world whose copies are an empty bordered grid, agent at (4, 4) facing DOWN."""
    w = make_world("craft", n, world_file)
    t = w.tables
    w.grid[:] = 0
    w.grid[:, 0, :] = w.grid[:, -1, :] = w.grid[:, :, 0] = w.grid[:, :, -1] = t.border
    w.px[:], w.py[:], w.facing[:] = 4, 4, DOWN
    w.inventory[:] = 0
    w.refresh()
    return w


def put(w: CraftWorld, x: int, y: int, kind: str, i: int = 0) -> None:
    w.grid[i, x, y] = w.tables.slot(kind)
    w.refresh()


def act(w: CraftWorld, *actions: int) -> None:
    for a in actions:
        w.step(np.full(w.num_envs, a), np.ones(w.num_envs, bool))


def inv(w: CraftWorld, i: int = 0) -> dict[str, int]:
    return w.inventory_of(i)


def reference_features(w: CraftWorld, i: int, view: int = 5, big: int = 25, pool: int = 5,
                       constant: float = 1.0) -> np.ndarray:
    """docs/paper.md section 3 features written the slow, obvious way (windows of the built-in file by default)."""
    s, (width, height) = w.num_slots, w.grid.shape[1:]
    g, px, py = w.grid[i], int(w.px[i]), int(w.py[i])

    def window(side: int) -> np.ndarray:
        out = np.zeros((side, side, s), np.float32)
        h = side // 2
        for wx in range(side):
            for wy in range(side):
                x, y = px - h + wx, py - h + wy
                if 0 <= x < width and 0 <= y < height and g[x, y] != 0:
                    out[wx, wy, g[x, y]] = 1
        return out

    small = window(view)
    blocks = big // pool
    pooled = window(big).reshape(blocks, pool, blocks, pool, s).max(axis=(1, 3))
    facing = np.eye(4, dtype=np.float32)[int(w.facing[i])]
    return np.concatenate([small.ravel(), pooled.ravel(), w.inventory[i].astype(np.float32), facing, [constant]])


# --- USE ----------------------------------------------------------------------
def test_use_picks_up_a_primitive():
    w = blank()
    put(w, 4, 3, "wood")
    act(w, USE)
    assert inv(w) == {"wood": 1} and w.grid[0, 4, 3] == 0
    act(w, USE)  # now facing an empty cell: nothing
    assert inv(w) == {"wood": 1}


def test_station_applies_every_ready_recipe_once_in_file_order():
    w = blank()
    put(w, 4, 3, "workbench")
    w.inventory[0, w.tables.slot("wood")] = 2
    w.inventory[0, w.tables.slot("plank")] = 1
    w.inventory[0, w.tables.slot("grass")] = 1
    act(w, USE)
    # stick <- wood and bed <- plank + grass, one of each; the second wood stays
    assert inv(w) == {"wood": 1, "stick": 1, "bed": 1}
    assert w.grid[0, 4, 3] == w.tables.slot("workbench")


def test_station_checks_inputs_held_at_the_moment_of_use():
    w = blank()
    put(w, 4, 3, "workbench")
    w.inventory[0, w.tables.slot("wood")] = 1
    w.inventory[0, w.tables.slot("iron")] = 1
    act(w, USE)  # stick is made, but shears <- stick + iron needed the stick before this USE
    assert inv(w) == {"stick": 1, "iron": 1}
    act(w, USE)
    assert inv(w) == {"shears": 1}


def test_station_use_in_turn_chains_recipes_as_the_authors_world(tmp_path):
    """``[rules] station_use = "in-turn"``: wood + iron at the workbench gives a stick, then shears, in one USE."""
    text = builtin_world_path("craft").read_text()
    path = tmp_path / "craft_in_turn.toml"
    path.write_text(text + '\n[rules]\nstation_use = "in-turn"\n')
    w = blank(world_file=str(path))
    assert w.tables.station_use == "in-turn"
    t = w.tables
    w.inventory[0, t.slot("wood")] = 1
    w.inventory[0, t.slot("iron")] = 1
    put(w, 4, 3, "workbench")
    act(w, USE)
    assert inv(w) == {"shears": 1}
    # each recipe still once per USE: two wood give one stick, the second wood stays
    w.inventory[0, :] = 0
    w.inventory[0, t.slot("wood")] = 2
    act(w, USE)
    assert inv(w) == {"wood": 1, "stick": 1}
    path.write_text(text + '\n[rules]\nstation_use = "chained"\n')
    with pytest.raises(WorldFileError, match="rules.station_use"):
        make_world("craft", 1, str(path))


def test_authors_variant_is_the_default_world_with_their_two_rules():
    """``--world-file authors``: the built-in file plus in-turn station use and a last feature of 0, nothing else."""
    ours, theirs = make_world("craft", 1), make_world("craft", 1, "authors")
    assert theirs.tables.station_use == "in-turn" and theirs.tables.windows.constant == 0.0
    assert ours.tables.station_use == "held" and ours.tables.windows.constant == 1.0
    assert theirs.spec.task_names == ours.spec.task_names and theirs.feature_size == ours.feature_size
    assert theirs.tables.recipes == ours.tables.recipes and theirs.tables.kind_names == ours.tables.kind_names


@pytest.mark.parametrize("value", ['"zero"', "true", "nan"])
def test_bad_constant_feature_names_the_key(tmp_path, value):
    path = _bad_file(tmp_path, "pool = 5\n", f"pool = 5\nconstant = {value}\n")
    with pytest.raises(WorldFileError, match=r"\[features\.constant\] the last feature's value must be a finite number"):
        make_world("craft", 1, str(path))


def test_station_with_missing_inputs_does_nothing():
    w = blank()
    put(w, 4, 3, "factory")
    w.inventory[0, w.tables.slot("iron")] = 1  # bridge needs wood too
    act(w, USE)
    assert inv(w) == {"iron": 1}


def test_bridge_clears_water_and_is_used_up():
    w = blank()
    put(w, 4, 3, "water")
    act(w, USE)
    assert w.grid[0, 4, 3] == w.tables.slot("water")  # no bridge: nothing
    w.inventory[0, w.tables.slot("bridge")] = 1
    act(w, USE)
    assert w.grid[0, 4, 3] == 0 and inv(w) == {}
    act(w, DOWN)
    assert (w.px[0], w.py[0]) == (4, 3)


def test_axe_clears_stone_and_is_kept():
    w = blank()
    put(w, 4, 3, "stone")
    put(w, 4, 2, "stone")
    w.inventory[0, w.tables.slot("axe")] = 1
    act(w, USE, DOWN, USE, DOWN)
    assert w.grid[0, 4, 3] == 0 and w.grid[0, 4, 2] == 0 and inv(w) == {"axe": 1}
    assert (w.px[0], w.py[0]) == (4, 2)


def test_use_facing_empty_or_boundary_does_nothing():
    w = blank()
    w.inventory[0, w.tables.slot("bridge")] = 1
    before = w.grid.copy()
    act(w, USE)  # empty cell below
    w.px[0], w.py[0] = 1, 1
    act(w, DOWN, USE, LEFT, USE)  # boundary below and left
    assert np.array_equal(w.grid, before) and inv(w) == {"bridge": 1}


# --- moves ----------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["wood", "toolshed", "water", "stone", "boundary"])
def test_moves_turn_always_and_move_only_into_empty_cells(kind):
    w = blank()
    put(w, 5, 4, kind)
    act(w, RIGHT)
    assert (w.px[0], w.py[0], w.facing[0]) == (4, 4, RIGHT)
    act(w, UP)
    assert (w.px[0], w.py[0], w.facing[0]) == (4, 5, UP)
    act(w, LEFT, DOWN)
    assert (w.px[0], w.py[0], w.facing[0]) == (3, 4, DOWN)


def test_boundary_blocks_at_the_edge():
    w = blank()
    w.px[0], w.py[0] = 1, 8
    act(w, LEFT, UP)
    assert (w.px[0], w.py[0], w.facing[0]) == (1, 8, UP)


# --- features ---------------------------------------------------------------------
def test_feature_layout_known_answers():
    w = blank()
    assert w.feature_size == 1076
    s = w.num_slots
    assert s == 21
    w.px[0], w.py[0] = 1, 1
    put(w, 2, 1, "wood")
    w.inventory[0, w.tables.slot("grass")] = 3
    act(w, RIGHT)  # blocked by the wood: turns right
    out = np.zeros((1, 1076), np.float32)
    w.write_features(out)
    f = out[0]
    wood, boundary = w.tables.slot("wood"), w.tables.slot("boundary")
    assert (wood, boundary) == (9, 1)
    # 5 x 5 window: wood at window (3, 2) -> (3 * 5 + 2) * 21 + 9
    assert f[366] == 1
    # boundary (0, 0) at window (1, 1); the agent's own cell (2, 2) is empty
    assert f[(1 * 5 + 1) * s + boundary] == 1 and not f[(2 * 5 + 2) * s: (2 * 5 + 3) * s].any()
    # window column wx = 0 is x = -1: outside the grid, all zero
    assert not f[0: 5 * s].any()
    # pooled: wood at big-window (13, 12) -> block (2, 2); boundary (9, 9) -> (20, 20) -> block (4, 4)
    assert f[525 + 12 * s + wood] == 1 and f[525 + 24 * s + boundary] == 1
    # block (0, 0) covers x, y in -11..-7: nothing
    assert not f[525: 525 + s].any()
    assert f[1050 + w.tables.slot("grass")] == 3.0
    assert f[1071: 1075].tolist() == [0, 0, 0, 1]
    assert f[1075] == 1.0
    assert np.array_equal(f, reference_features(w, 0))


@pytest.mark.parametrize(("world_file", "constant"), [(None, 1.0), ("authors", 0.0)])
def test_features_match_reference_and_sparse_scatter_along_random_play(world_file, constant):
    """The dense and sparse features against the slow reference; the authors' world's last feature is 0
    (its sparse list keeps that entry, with value 0, so the facing entry stays second from last)."""
    env = make_sketch_env("craft", 6, world_file=world_file)
    env.reset(seed=3)
    w = env.world
    rng = np.random.default_rng(0)
    tracked = np.zeros((6, w.feature_size), np.float32)
    idx = np.zeros((6, w.max_active), np.int32)
    val = np.zeros((6, w.max_active), np.float32)
    cnt = np.zeros(6, np.int32)
    for _ in range(150):
        r = env.step(rng.integers(0, 6, 6))
        env.restart(r.terminated | r.truncated)
        w.write_features(tracked)
        w.write_active(idx, val, cnt)
        for i in range(6):
            ref = reference_features(w, i, constant=constant)
            assert np.array_equal(tracked[i], ref)
            k = cnt[i]
            assert np.all(np.diff(idx[i, :k]) > 0) and not idx[i, k:].any() and not val[i, k:].any()
            scattered = np.zeros(w.feature_size, np.float32)
            scattered[idx[i, :k]] = val[i, :k]
            assert np.array_equal(scattered, ref)
    rows = np.array([4, 1])
    part = np.full((2, w.feature_size), 7.0, np.float32)
    w.write_features(part, rows)
    assert np.array_equal(part, tracked[rows])
    w.write_active(idx[:2], val[:2], cnt[:2], rows)
    assert cnt[0] == np.count_nonzero(tracked[4]) + (constant == 0) <= w.max_active


# --- generation -------------------------------------------------------------------
@pytest.mark.parametrize("task", ["make plank", "get gold", "get gem"])
def test_generation_invariants(task):
    env = make_sketch_env("craft", 200, tasks=[task])
    env.reset(seed=11)
    w, t = env.world, env.world.tables
    counts = np.stack([(w.grid == k).sum(axis=(1, 2)) for k in range(t.num_slots)], axis=1)
    for name, n in (("iron", 4), ("grass", 4), ("wood", 4), ("toolshed", 1), ("workbench", 1), ("factory", 1),
                    ("boundary", 36)):
        assert np.all(counts[:, t.slot(name)] == n), name
    assert np.all(w.grid[np.arange(200), w.px, w.py] == 0)
    assert np.all(w.facing == DOWN) and not w.inventory.any()
    treasure = {"get gold": ("gold", "water"), "get gem": ("gem", "stone")}.get(task)
    if treasure is None:
        for name in ("gold", "gem", "water", "stone"):
            assert not counts[:, t.slot(name)].any()
        return
    kind, surround = (t.slot(n) for n in treasure)
    assert np.all(counts[:, kind] == 1)
    assert np.all((counts[:, surround] >= 3) & (counts[:, surround] <= 5))
    columns = set()
    for i in range(200):
        (x,), (y,) = np.nonzero(w.grid[i] == kind)
        assert y == 1
        columns.add(int(x))
        around = w.grid[i, x - 1: x + 2, 0:3]
        assert np.all((around == surround) | (around == t.border) | (around == kind))
        assert (around == surround).sum() == counts[i, surround]
    assert columns == set(range(1, 9))


# --- batching and seeds -------------------------------------------------------------
def _rollout(n, seed, actions):
    env = make_sketch_env("craft", n)
    env.reset(seed=seed)
    feats = np.zeros((n, env.world.feature_size), np.float32)
    trace = []
    for a in actions:
        r = env.step(a)
        env.write_features(feats)
        trace.append((feats.copy(), r.reward.copy(), r.terminated.copy(), r.truncated.copy(), r.forced.copy()))
        env.restart(r.terminated | r.truncated)
    return trace


def test_batch_agrees_with_single_copies_step_for_step():
    n, steps = 5, 120
    actions = np.random.default_rng(1).integers(0, 6, (steps, n))
    batch = _rollout(n, 100, actions)
    for i in range(n):
        single = _rollout(1, 100 + i, actions[:, i: i + 1])
        for b, s in zip(batch, single, strict=True):
            for x, y in zip(b, s, strict=True):
                assert np.array_equal(x[i], y[0])


def test_same_seed_same_worlds_different_seed_different():
    actions = np.random.default_rng(2).integers(0, 6, (40, 4))
    a, b, c = _rollout(4, 7, actions), _rollout(4, 7, actions), _rollout(4, 8, actions)
    assert all(np.array_equal(x[0], y[0]) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0][0], c[0][0])


# --- bad input --------------------------------------------------------------------------
def _bad_file(tmp_path, old: str, new: str):
    text = builtin_world_path("craft").read_text()
    assert old in text
    path = tmp_path / "bad_craft.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_syntax_error_names_the_file(tmp_path):
    path = _bad_file(tmp_path, 'name = "craft"', 'name = "craft')
    with pytest.raises(WorldFileError, match="bad_craft.toml.*TOML syntax error"):
        make_world("craft", 1, str(path))


def test_unknown_kind_in_a_recipe(tmp_path):
    path = _bad_file(tmp_path, "inputs = { wood = 1 }", "inputs = { woood = 1 }")
    with pytest.raises(WorldFileError, match=r"bad_craft.toml: \[recipes\[0\]\.inputs\.woood\] unknown kind 'woood'"):
        make_world("craft", 1, str(path))


def test_recipe_cycle(tmp_path):
    path = _bad_file(tmp_path, "inputs = { wood = 1 }", "inputs = { stick = 1 }")  # plank <- stick <- wood ...
    path.write_text(path.read_text().replace('output = "stick"\ninputs = { wood = 1 }',
                                             'output = "stick"\ninputs = { plank = 1 }'))
    with pytest.raises(WorldFileError, match=r"bad_craft.toml: \[recipes\[\d\]\] recipe cycle: .*plank.*stick"):
        make_world("craft", 1, str(path))


def test_sketch_symbol_the_world_cannot_interpret(tmp_path):
    path = _bad_file(tmp_path, 'sketch = ["get wood", "use toolshed"]', 'sketch = ["get wood", "use oven"]')
    with pytest.raises(WorldFileError, match=r"\[tasks\[0\] \('make plank'\)\.sketch\] symbol 'use oven'"):
        make_world("craft", 1, str(path))


def test_unknown_goal_kind(tmp_path):
    path = _bad_file(tmp_path, 'goal = "plank"', 'goal = "plonk"')
    with pytest.raises(WorldFileError, match=r"\[tasks\[0\] \('make plank'\)\.goal\] unknown goal kind 'plonk'"):
        make_world("craft", 1, str(path))


def test_unknown_task_name():
    with pytest.raises(UnknownTaskError, match="unknown task 'make cake'.*'make plank'"):
        make_sketch_env("craft", 2, tasks=["make cake"])


def test_bad_actions():
    env = make_sketch_env("craft", 3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action 9 out of range \[0, 5\].*5=STOP"):
        env.step(np.array([0, 9, 1]))
    with pytest.raises(ValueError, match=r"shape \(3,\), got shape \(2,\)"):
        env.step(np.array([0, 1]))
    with pytest.raises(ValueError, match=r"craft action 7 out of range \[0, 4\]"):
        env.world.step(np.array([7, 0, 0]), np.ones(3, bool))


def test_feature_buffers_and_rows_checks():
    env = make_sketch_env("craft", 200)
    env.reset(seed=5)
    w = env.world
    out = np.zeros((200, w.feature_size), np.float32)
    w.write_features(out)
    first = out.copy()
    out[:] = 5.0  # the caller scribbles on the tracked buffer...
    w.forget_feature_buffer()  # ...and says so: the next write is a full one
    w.write_features(out)
    assert np.array_equal(out, first)
    idx = np.zeros((200, w.max_active), np.int32)
    val = np.zeros((200, w.max_active), np.float32)
    cnt = np.zeros(200, np.int32)
    w.write_active(idx, val, cnt)
    assert cnt.max() <= w.max_active and np.array_equal(cnt, np.count_nonzero(first, axis=1))
    with pytest.raises(ValueError, match="rows must be distinct"):
        w.write_active(idx, val, cnt, np.zeros(200, np.int64))
    with pytest.raises(ValueError, match=r"rows out of range \[0, 200\)"):
        w.write_features(out[:2], np.array([0, 200]))
    with pytest.raises(ValueError, match=r"out must have shape \(rows, 1076\)"):
        w.write_features(np.zeros((200, 10), np.float32))
    with pytest.raises(ValueError, match=r"indices int32 \(M, 147\)"):
        w.write_active(idx[:, :10], val[:, :10], cnt)


def test_refresh_after_editing_by_hand():
    w = blank()
    out = np.zeros((1, w.feature_size), np.float32)
    w.write_features(out)
    w.grid[0, 4, 3] = w.tables.slot("gem")
    w.inventory[0, w.tables.slot("rope")] = 2
    w.refresh()
    w.write_features(out)
    assert np.array_equal(out[0], reference_features(w, 0))
    assert out[0, (2 * 5 + 1) * 21 + w.tables.slot("gem")] == 1 and out[0, 1050 + w.tables.slot("rope")] == 2


@pytest.mark.parametrize(("old", "new", "message"), [
    ('station = "toolshed"\noutput = "plank"', 'station = "wood"\noutput = "plank"',
     r"\[recipes\[0\]\.station\] 'wood' is not a station"),
    ('inputs = { wood = 1 }', 'inputs = { wood = 0 }', r"\[recipes\[0\]\.inputs\.wood\] expected a count >= 1, got 0"),
    ('clears = "water"', 'clears = "boundary"', r"\[tools\[0\]\.clears\] the border kind 'boundary' cannot be cleared"),
    ('kind = "iron"\ncount = 4', 'kind = "iron"\ncount = 60', r"\[generation\.place\] \d+ cells needed"),
    ('facing = "DOWN"', 'facing = "NORTH"', r"\[generation\.facing\] expected one of DOWN, UP, LEFT, RIGHT"),
    ('stations = ["toolshed", "workbench", "factory"]', 'stations = ["toolshed", "workbench", "wood"]',
     r"\['wood'\] listed both as stations and primitives"),
    ("treasure_row = 1", "treasure_row = 9", r"\[generation\.treasure_row\] the treasure row must be inside the border"),
    ("treasure_row = 1\n", "", r"\[generation\.treasure_row\] missing"),
    ("view = 5", "view = 4", r"\[features\.view\] a window centred on the agent has an odd side, got 4"),
    ("pool = 5", "pool = 4", r"\[features\.pool\] the pooled window \(25\) must be a multiple of pool"),
    ("window = 25", "window = 0", r"\[features\.window\] expected an integer >= 1, got 0"),
    ("[features]", "[featurez]", r"\[features\] missing"),
])
def test_more_bad_world_files(tmp_path, old, new, message):
    with pytest.raises(WorldFileError, match=message):
        make_world("craft", 1, str(_bad_file(tmp_path, old, new)))


def test_windows_and_treasure_row_come_from_the_world_file(tmp_path):
    path = _bad_file(tmp_path, "view = 5\nwindow = 25\npool = 5", "view = 3\nwindow = 15\npool = 3")
    path.write_text(path.read_text().replace("treasure_row = 1", "treasure_row = 2"))
    w = make_world("craft", 3, str(path))
    s = w.num_slots
    assert w.feature_size == 9 * s + 25 * s + s + 5
    w.reset(np.ones(3, bool), np.full(3, w.spec.task_index("get gold")), rng.seed_states([0, 1, 2]))
    gold = w.tables.slot("gold")
    assert all((w.grid[i][:, 2] == gold).sum() == 1 for i in range(3))
    out = np.zeros((3, w.feature_size), np.float32)
    w.write_features(out)
    for i in range(3):
        assert np.array_equal(out[i], reference_features(w, i, 3, 15, 3))


def test_a_new_recipe_book_needs_no_code(tmp_path):
    """A fourth station and a recipe with a count of 2, added in the world file only."""
    text = builtin_world_path("craft").read_text()
    text = text.replace('"gold", "gem",\n', '"gold", "gem", "oven",\n', 1)
    text = text.replace('stations = ["toolshed", "workbench", "factory"]',
                        'stations = ["toolshed", "workbench", "factory", "oven"]')
    text = text.replace("[[tools]]", '[[recipes]]\nstation = "oven"\noutput = "ladder"\ninputs = { stick = 2 }\n\n[[tools]]', 1)
    path = tmp_path / "oven.toml"
    path.write_text(text)
    w = make_world("craft", 1, str(path))
    t = w.tables
    assert t.num_slots == 22 and w.feature_size == 2 * 25 * 22 + 22 + 5
    w.grid[:] = 0
    w.grid[0, 0, :] = w.grid[0, -1, :] = w.grid[0, :, 0] = w.grid[0, :, -1] = t.border
    w.grid[0, 4, 3] = t.slot("oven")
    w.px[:], w.py[:], w.facing[:] = 4, 4, DOWN
    w.inventory[:] = 0
    w.inventory[0, t.slot("stick")] = 3
    w.refresh()
    act(w, USE)
    assert w.inventory_of(0) == {"stick": 1, "ladder": 1}
