"""The maze world: generation rules, doors and keys, sensors, determinism, bad world files."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import sketchrl  # noqa: F401  (registers the Gymnasium ids)
from sketchrl.env import make_sketch_env, make_world
from sketchrl.spec import WorldFileError, builtin_world_path, parse_world_spec, read_toml
from sketchrl.worlds.maze.world import ACTION_NAMES, USE, MazeWorld

DOWN, UP, LEFT, RIGHT = (ACTION_NAMES.index(a) for a in ("DOWN", "UP", "LEFT", "RIGHT"))
STOP = len(ACTION_NAMES)
RAW = read_toml(builtin_world_path("maze"))


def spec_from(mutate=None, path="test_maze.toml"):
    data = copy.deepcopy(RAW)
    if mutate is not None:
        mutate(data)
    return parse_world_spec(data, path, "maze")


def world_for(n, task_names=None, seed=0):
    """n copies reset with their tasks cycling through ``task_names`` (default all), seeds seed..seed+n-1."""
    from sketchrl import rng

    world = make_world("maze", n)
    names = task_names or world.spec.task_names
    tasks = np.array([world.spec.task_index(names[i % len(names)]) for i in range(n)], np.int64)
    states = rng.seed_states(seed + np.arange(n))
    world.reset(np.ones(n, bool), tasks, states)
    return world, tasks


def walk_rooms(world, i, task):
    """The rooms of copy i's walk, start room first."""
    x, y = (int(v) for v in world.start_room[i])
    rooms = [(x, y)]
    for symbol in world.spec.tasks[task].sketch:
        dx, dy = world.config.moves[symbol]
        x, y = x + dx, y + dy
        rooms.append((x, y))
    return rooms


def act(world, actions):
    actions = np.asarray(actions, np.int64)
    world.step(actions, np.ones(len(actions), bool))


def features(world):
    out = np.zeros((world.num_envs, world.feature_size), np.float32)
    world.write_features(out)
    return out


# --- generation ----------------------------------------------------------------------


def test_board_is_bounding_box_plus_zero_or_one_room_each_side():
    world, tasks = world_for(400)
    s = world.config.room_size
    grown = {"x": set(), "y": set()}
    for i, t in enumerate(tasks):
        rooms = walk_rooms(world, i, t)
        xs, ys = [r[0] for r in rooms], [r[1] for r in rooms]
        # the walk stays on the board; extra rooms on each side are 0 or 1
        left, right = min(xs), world.rooms[i, 0] - 1 - max(xs)
        down, up = min(ys), world.rooms[i, 1] - 1 - max(ys)
        assert {left, right, down, up} <= {0, 1}, (i, left, right, down, up)
        grown["x"].add((left, right))
        grown["y"].add((down, up))
        assert tuple(world.board_size[i]) == (s * world.rooms[i, 0] + 1, s * world.rooms[i, 1] + 1)
        assert tuple(world.goal_room[i]) == rooms[-1]
        # the agent starts at the centre of the start room
        assert tuple(world.pos[i]) == (s * rooms[0][0] + s // 2, s * rooms[0][1] + s // 2)
        assert world.board(i).shape == tuple(world.board_size[i])
    assert grown["x"] == grown["y"] == {(0, 0), (0, 1), (1, 0), (1, 1)}
    assert world.rooms[:, 0].max() <= world.max_rooms[0] and world.rooms[:, 1].max() <= world.max_rooms[1]


def test_door_mid_wall_on_every_wall_the_walk_crosses():
    world, tasks = world_for(200)
    s, c = world.config.room_size, world.config.room_size // 2
    for i, t in enumerate(tasks):
        doors = {(x, y) for x, y, _ in world.doors(i)}
        rooms = walk_rooms(world, i, t)
        for (ax, ay), (bx, by) in zip(rooms, rooms[1:], strict=False):
            if ax != bx:
                cell = (s * max(ax, bx), s * ay + c)
            else:
                cell = (s * ax + c, s * max(ay, by))
            assert cell in doors, (i, rooms, cell, doors)
        board = world.board(i)
        for x, y, _ in world.doors(i):
            # doors lie on inner walls, never on the outer ring or a corner
            assert (x % s == 0) != (y % s == 0)
            assert 0 < x < board.shape[0] - 1 and 0 < y < board.shape[1] - 1


def test_keys_lie_in_the_room_before_their_door_near_its_centre():
    world, tasks = world_for(400)
    s, c = world.config.room_size, world.config.room_size // 2
    lo, hi = world.config.key_offset_min, world.config.key_offset_max
    keyed, walk_doors, offsets = 0, 0, set()
    for i, t in enumerate(tasks):
        rooms = walk_rooms(world, i, t)
        for k in range(world.n_keys[i]):
            d = world.key_door[i, k]
            rx, ry = world.door_rooms[i, d, :2]
            ox, oy = world.key_x[i, k] - (s * rx + c), world.key_y[i, k] - (s * ry + c)
            assert lo <= ox <= hi and lo <= oy <= hi
            offsets.add((int(ox), int(oy)))
            assert world.door_locked[i, d]
        # the first doors are the walk's, in order; their "before" room is the walk's room before
        n_walk = len(rooms) - 1
        for d in range(n_walk):
            assert tuple(world.door_rooms[i, d, :2]) == rooms[d]
            assert tuple(world.door_rooms[i, d, 2:]) == rooms[d + 1]
        walk_doors += n_walk
        keyed += int(np.sum(world.key_door[i, : world.n_keys[i]] < n_walk))
    assert offsets == {(x, y) for x in range(lo, hi + 1) for y in range(lo, hi + 1)}
    assert 0.45 < keyed / walk_doors < 0.55, keyed / walk_doors  # key_probability 0.5, ~1000 doors


def test_extra_doors_only_when_both_sides_have_several_rooms():
    world, tasks = world_for(400)
    extra_seen = 0
    for i, t in enumerate(tasks):
        n_walk = len(world.spec.tasks[t].sketch)
        n_extra = world.n_doors[i] - n_walk
        rx, ry = world.rooms[i]
        if rx == 1 or ry == 1:
            assert n_extra == 0
        else:
            assert 0 <= n_extra <= min(rx, ry)
            extra_seen += n_extra
        # extra doors go right or down from their "before" room
        for d in range(n_walk, world.n_doors[i]):
            dx = world.door_rooms[i, d, 2] - world.door_rooms[i, d, 0]
            dy = world.door_rooms[i, d, 3] - world.door_rooms[i, d, 1]
            assert (dx, dy) in ((1, 0), (0, -1))
    assert extra_seen > 100


def test_same_seed_same_mazes_different_seed_different_mazes():
    a, _ = world_for(50, seed=3)
    b, _ = world_for(50, seed=3)
    c, _ = world_for(50, seed=4)
    for name in ("rooms", "start_room", "n_doors", "door_x", "door_y", "n_keys", "key_x", "key_y", "pos"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not (np.array_equal(a.rooms, c.rooms) and np.array_equal(a.door_x, c.door_x)
                and np.array_equal(a.key_x, c.key_x))


# --- doors, keys and USE, on a constructed maze --------------------------------------------


def build(world, i, rooms, start, goal, doors, keys, pos):
    """Write a hand-made maze into copy i: doors [(x, y, room_a, room_b)], keys [(x, y, door index)]."""
    world.rooms[i] = rooms
    world.start_room[i] = start
    world.goal_room[i] = goal
    world.pos[i] = pos
    world.n_doors[i] = len(doors)
    world.door_locked[i] = False
    for d, (x, y, ra, rb) in enumerate(doors):
        world.door_x[i, d], world.door_y[i, d] = x, y
        world.door_rooms[i, d] = (*ra, *rb)
    world.n_keys[i] = len(keys)
    world.key_alive[i] = False
    for k, (x, y, d) in enumerate(keys):
        world.key_x[i, k], world.key_y[i, k], world.key_door[i, k] = x, y, d
        world.key_alive[i, k] = True
        world.door_locked[i, d] = True


def two_by_two(world, i=0, pos=(5, 3)):
    """Rooms (0,0) (1,0) (0,1) (1,1); locked door (6,3) between the lower rooms with its key at (4,4);
    open door (9,6) between (1,0) and (1,1); locked door (6,9) between (1,1) and (0,1), key (10,10)."""
    build(world, i, rooms=(2, 2), start=(0, 0), goal=(1, 0),
          doors=[(6, 3, (0, 0), (1, 0)), (9, 6, (1, 0), (1, 1)), (6, 9, (1, 1), (0, 1))],
          keys=[(4, 4, 0), (10, 10, 2)], pos=pos)


def test_locked_door_blocks_and_use_on_its_key_opens_it():
    world = make_world("maze", 1)
    two_by_two(world, pos=(5, 3))
    act(world, [RIGHT])
    assert tuple(world.pos[0]) == (5, 3)  # (6, 3) is locked
    act(world, [UP])
    act(world, [RIGHT])
    assert tuple(world.pos[0]) == (5, 4)  # walls block too
    act(world, [LEFT])
    act(world, [USE])
    assert world.key_alive[0].tolist()[:2] == [False, True] and not world.door_locked[0, 0]
    assert world.door_locked[0, 2]
    for a in (RIGHT, DOWN, RIGHT, RIGHT):
        act(world, [a])
    assert tuple(world.pos[0]) == (7, 3)  # through the opened door into room (1, 0)
    assert world.goal_reached(np.zeros(1, np.int64))[0]


def test_use_elsewhere_changes_nothing():
    world = make_world("maze", 1)
    two_by_two(world, pos=(3, 3))
    before = {k: v.copy() for k, v in vars(world).items() if isinstance(v, np.ndarray)}
    for _ in range(3):
        act(world, [USE])
    for k, v in before.items():
        assert np.array_equal(v, getattr(world, k)), k


def test_copies_not_acting_do_not_move():
    world = make_world("maze", 2)
    two_by_two(world, 0, pos=(3, 3))
    two_by_two(world, 1, pos=(3, 3))
    world.step(np.array([UP, UP]), np.array([True, False]))
    assert world.pos.tolist() == [[3, 4], [3, 3]]


def test_goal_room_of_a_cell_is_floor_division_so_its_left_doorway_counts():
    world = make_world("maze", 1)
    two_by_two(world, pos=(5, 3))  # last floor cell of room (0, 0), next to the door into goal room (1, 0)
    world.door_locked[0] = False
    tasks = np.zeros(1, np.int64)
    assert not world.goal_reached(tasks)[0]
    act(world, [RIGHT])  # the doorway (6, 3) belongs to room (1, 0)
    assert tuple(world.pos[0]) == (6, 3) and world.goal_reached(tasks)[0]
    act(world, [RIGHT])
    assert world.goal_reached(tasks)[0]
    for a in (RIGHT, RIGHT, UP, UP, UP):  # into the doorway (9, 6): room (1, 1), not the goal
        act(world, [a])
    assert tuple(world.pos[0]) == (9, 6) and not world.goal_reached(tasks)[0]


# --- sensors ----------------------------------------------------------------------------


def strength(dx, dy, radius=10.0):
    return max(0.0, radius - np.hypot(dx, dy)) / radius


def test_sensor_features_known_answers():
    world = make_world("maze", 3)
    two_by_two(world, 0, pos=(3, 3))  # centre of room (0, 0)
    two_by_two(world, 1, pos=(9, 3))  # centre of room (1, 0)
    two_by_two(world, 2, pos=(6, 3))  # standing in the locked doorway: counts as room (1, 0)
    f = features(world)
    # room (0,0): locked door (6,3) straight right at 3; key (4,4) up-right at sqrt 2;
    # door (9,6) joins (1,0)-(1,1) and door (6,9), key (10,10) are elsewhere: unseen
    d, k = strength(3, 0), strength(1, 1)
    np.testing.assert_allclose(f[0], [0, d, d, d, 0, 0, 0, 0, 0, k, 0, k], rtol=1e-6)
    # room (1,0): locked door (6,3) straight left at 3; open door (9,6) straight up at 3; key (4,4) unseen
    np.testing.assert_allclose(f[1], [d, 0, d, d, d, d, 0, d, 0, 0, 0, 0], rtol=1e-6)
    # on the door itself: distance 0 reads 1 on all four sensors; door (9,6) up-right at (3, 3)
    e = strength(3, 3)
    np.testing.assert_allclose(f[2], [1, 1, 1, 1, 0, e, 0, e, 0, 0, 0, 0], rtol=1e-6)
    # picking up the key turns the door's reading from "locked" into "open"
    world.pos[0] = (4, 4)
    act(world, [USE, USE, USE])
    world.pos[0] = (3, 3)
    np.testing.assert_allclose(features(world)[0], [0, 0, 0, 0, 0, d, d, d, 0, 0, 0, 0], rtol=1e-6)
    # rows select copies
    out = np.zeros((1, 12), np.float32)
    world.write_features(out, np.array([1]))
    np.testing.assert_allclose(out[0], f[1])


def test_doorway_sensing_door_senses_the_doorway_alone():
    """``doorway_sensing = "door"`` (the authors' light world): in a doorway only that door is sensed."""
    spec = spec_from(lambda d: d["maze"].update(doorway_sensing="door"))
    world = MazeWorld(spec, 3)
    two_by_two(world, 0, pos=(3, 3))  # centre of room (0, 0): as with the default
    two_by_two(world, 1, pos=(9, 3))  # centre of room (1, 0)
    two_by_two(world, 2, pos=(9, 6))  # in the open doorway (9, 6); the default also senses door (6, 3)
    world.door_locked[2, 0] = False
    f = features(world)
    default = MazeWorld(spec_from(), 3)
    for name in ("rooms", "start_room", "goal_room", "pos", "n_doors", "door_x", "door_y", "door_rooms",
                 "door_locked", "n_keys", "key_x", "key_y", "key_door", "key_alive"):
        getattr(default, name)[:] = getattr(world, name)
    g = features(default)
    np.testing.assert_array_equal(f[:2], g[:2])
    np.testing.assert_allclose(f[2], [0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0], rtol=1e-6)
    # the default senses the doorway's room (1, 1): also locked door (6, 9) up-left at (3, 3), key (10, 10)
    e, k = strength(3, 3), strength(1, 4)
    np.testing.assert_allclose(g[2], [e, 0, 0, e, 1, 1, 1, 1, 0, k, 0, k], rtol=1e-6)
    # the world file's check
    with pytest.raises(WorldFileError, match="maze.doorway_sensing"):
        MazeWorld(spec_from(lambda d: d["maze"].update(doorway_sensing="wall")), 1)


def test_sensor_radius_comes_from_the_world_file():
    spec = spec_from(lambda d: d["maze"].update(sensor_radius=2.5))
    world = MazeWorld(spec, 1)
    two_by_two(world, pos=(3, 3))
    f = features(world)[0]
    assert f[:4].tolist() == [0, 0, 0, 0]  # the door at distance 3 is out of range
    k = strength(1, 1, 2.5)
    np.testing.assert_allclose(f[8:], [0, k, 0, k], rtol=1e-6)


def test_features_stay_in_the_declared_box_on_random_play():
    env = make_sketch_env("maze", 64)
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    out = np.zeros((64, 12), np.float32)
    for _ in range(150):
        r = env.step(rng.integers(0, STOP + 1, 64))
        env.write_features(out)
        assert out.min() >= env.world.feature_low and out.max() <= env.world.feature_high
        env.restart(r.terminated | r.truncated)


# --- batch equals singles ------------------------------------------------------------------


def test_batch_matches_single_envs_on_same_seeds_and_actions():
    n, steps = 12, 120
    rng = np.random.default_rng(11)
    actions = rng.integers(0, STOP + 1, (steps, n))

    def run(env, cols):
        env.reset(seed=[100 + c for c in cols])
        out = np.zeros((len(cols), 12), np.float32)
        trace = []
        for t in range(steps):
            r = env.step(actions[t, cols])
            env.write_features(out)
            trace.append((out.copy(), r.reward.copy(), r.terminated.copy(), env.world.pos.copy(), env.task.copy()))
            env.restart(r.terminated | r.truncated)
        return trace

    batch = run(make_sketch_env("maze", n), list(range(n)))
    for c in range(n):
        single = run(make_sketch_env("maze", 1), [c])
        for t in range(steps):
            for b, s in zip(batch[t], single[t], strict=True):
                assert np.array_equal(b[c], s[0]), (c, t)


# --- Gymnasium and pictures -----------------------------------------------------------------


def test_gymnasium_env_and_native_vector_env():
    env = gym.make("sketchrl/Maze-v0", task="room 6", render_mode="ansi")
    obs, info = env.reset(seed=0)
    assert obs["features"].shape == (12,) and info["sketch"] == ("up", "right", "up")
    text = env.render()
    assert "locked door" in text and "goal room" in text and "@@" in text
    vec = gym.make_vec("sketchrl/Maze-v0", num_envs=7)
    assert type(vec).__name__ == "SketchVectorEnv"
    obs, _ = vec.reset(seed=1)
    assert obs["features"].shape == (7, 12)
    obs, reward, term, trunc, _ = vec.step(np.full(7, STOP))
    assert reward.shape == (7,)


def test_rgb_picture_shows_the_board_at_one_size_for_all_boards():
    world, _ = world_for(40)
    shapes = {world.render_rgb(i).shape for i in range(40)}
    assert len({tuple(b) for b in world.board_size}) > 1 and len(shapes) == 1
    image = world.render_rgb(0)
    max_w, max_h = world.max_board
    tile = image.shape[0] // max_h
    assert image.dtype == np.uint8 and image.shape == (max_h * tile, max_w * tile, 3)
    w, h = (int(v) for v in world.board_size[0])
    top, left = (max_h - h) // 2 * tile, (max_w - w) // 2 * tile
    colours = world.config.colours

    def at(x, y):  # a pixel inside cell (x, y), away from grid lines and letters; rows count down
        return tuple(image[top + (h - 1 - y) * tile + 2, left + x * tile + 2])

    x, y = world.pos[0]
    assert at(x, y) == colours["agent"]
    assert at(0, 0) == colours["wall"]
    gx, gy = world.goal_room[0] * world.config.room_size + 1
    assert at(gx, gy) == colours["goal"]
    fx, fy = world.start_room[0] * world.config.room_size + 1
    assert at(fx, fy) in (colours["floor"], colours["key"])


# --- bad world files ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "mutate, key, message",
    [
        (lambda d: d["world"].update(symbols=["left", "right", "up", "down", "jump"]), "world.symbols",
         "'jump' is not a direction"),
        (lambda d: d["tasks"][0].update(sketch=["left", "north"]), "sketch", "'north' is not defined"),
        (lambda d: (d["world"].pop("symbols"), d["tasks"][2].update(sketch=["left", "north"])),
         "tasks[2] ('room 3').sketch", "'north' is not a direction"),
        (lambda d: d["maze"].update(key_probability=1.5), "maze.key_probability", "probability"),
        (lambda d: d["maze"].update(extra_door_key_probability="half"), "maze.extra_door_key_probability",
         "expected int or float"),
        (lambda d: d["maze"]["moves"].update(up=[1, 1]), "maze.moves.up", "unit step"),
        (lambda d: d["maze"]["moves"].pop("down"), "maze.moves", "'down'"),
        (lambda d: d["maze"].update(key_offset_max=3), "maze.key_offset_min", "leave the room"),
        (lambda d: d["maze"].update(room_size=2), "maze.room_size", ">= 3"),
        (lambda d: d["maze"].pop("sensor_radius"), "maze.sensor_radius", "missing"),
        (lambda d: d["maze"].update(sensor_radius=0), "maze.sensor_radius", "> 0"),
        (lambda d: d["maze"].update(extra_door_directions=["diagonal"]), "maze.extra_door_directions",
         "'diagonal'"),
        (lambda d: d["render"]["glyphs"].update(key="kk"), "render.glyphs.key", "one character"),
        (lambda d: d["render"]["colours"].update(wall=[0, 0, 300]), "render.colours.wall", "0..255"),
        (lambda d: d.pop("maze"), "maze", "missing"),
    ],
)
def test_bad_world_files_name_file_and_key(mutate, key, message):
    with pytest.raises(WorldFileError, match=message) as e:
        MazeWorld(spec_from(mutate, "bad_maze.toml"), 1)
    assert key in e.value.key and "bad_maze.toml" in str(e.value)


def test_a_new_task_in_the_world_file_needs_no_code():
    spec = spec_from(lambda d: d["tasks"].append({"name": "long way", "sketch": ["right"] * 4 + ["up"]}))
    world = MazeWorld(spec, 3)
    assert world.max_rooms[0] >= 7
    from sketchrl import rng

    t = spec.task_index("long way")
    world.reset(np.ones(3, bool), np.full(3, t), rng.seed_states([0, 1, 2]))
    assert (world.goal_room - world.start_room).tolist() == [[4, 1]] * 3


def test_world_rejects_bad_actions_and_buffers():
    world = make_world("maze", 2)
    two_by_two(world, 0, pos=(3, 3))
    two_by_two(world, 1, pos=(3, 3))
    with pytest.raises(ValueError, match="out of range"):
        world.step(np.array([UP, USE + 1]), np.ones(2, bool))
    with pytest.raises(ValueError, match="out of range"):
        world.step(np.array([-1, UP]), np.ones(2, bool))
    assert world.pos.tolist()[0] == [3, 4]  # valid copies still stepped
    world.step(np.array([USE + 1, UP]), np.array([False, True]))  # bad but not acting: ignored
    with pytest.raises(ValueError, match="integers"):
        world.step(np.array([0.5, 1.0]), np.ones(2, bool))
    with pytest.raises(ValueError, match="shape"):
        world.write_features(np.zeros((2, 11), np.float32))
    with pytest.raises(ValueError, match="rows out of range"):
        world.write_features(np.zeros((1, 12), np.float32), np.array([2]))


def test_the_authors_light_world_file_loads():
    """The shipped variant "authors": their layout (their D = y + 1 = "up" here) and doorway sensing."""
    env = make_sketch_env("maze", 2, world_file="authors")
    world = env.world
    assert world.config.doorway_sensing == "door"
    assert world.config.extra_door_directions == ("right", "up")
    assert (world.config.extra_door_rooms, world.config.shared_key_cell) == ("has-all-neighbours", "last")
    assert [t.sketch for t in world.spec.tasks][:5] == [
        ("left", "left"), ("left", "up"), ("right", "up"), ("down", "left"), ("down", "right")]


def reset_all(world, seed=0):
    from sketchrl import rng

    n = world.num_envs
    tasks = np.arange(n, dtype=np.int64) % len(world.spec.tasks)
    world.reset(np.ones(n, bool), tasks, rng.seed_states(seed + np.arange(n)))
    return tasks


def test_extra_door_rooms_all_neighbours_never_start_in_the_last_row_or_column():
    """``extra_door_rooms = "has-all-neighbours"`` with right / up: an extra door's room is never the last
    column or row (the authors' rule), where the default draws them there too."""
    def extra_doors(world, tasks):
        rooms = []
        for i, t in enumerate(tasks):
            walk = len(world.spec.tasks[t].sketch)
            for d in range(walk, int(world.n_doors[i])):
                rooms.append((*world.door_rooms[i, d, :2], *world.rooms[i], *world.door_rooms[i, d, 2:]))
        return np.array(rooms)

    up = lambda d: d["maze"].update(extra_door_directions=["right", "up"])  # noqa: E731
    authors = MazeWorld(spec_from(lambda d: (up(d), d["maze"].update(extra_door_rooms="has-all-neighbours"))), 3000)
    default = MazeWorld(spec_from(up), 3000)
    a = extra_doors(authors, reset_all(authors))
    b = extra_doors(default, reset_all(default))
    assert len(a) > 1000 and len(b) > 1000
    # (rx, ry, rooms_x, rooms_y, to_x, to_y)
    assert (a[:, 0] <= a[:, 2] - 2).all() and (a[:, 1] <= a[:, 3] - 2).all()
    assert ((b[:, 0] == b[:, 2] - 1) | (b[:, 1] == b[:, 3] - 1)).any()
    for rows in (a, b):  # both rules lead to a room on the board
        assert ((rows[:, 4] < rows[:, 2]) & (rows[:, 5] < rows[:, 3])).all()
    with pytest.raises(WorldFileError, match="maze.extra_door_rooms"):
        MazeWorld(spec_from(lambda d: d["maze"].update(extra_door_rooms="any")), 1)


def test_shared_key_cell_last_replaces_the_earlier_key_and_opens_its_door():
    """``shared_key_cell = "last"``: no two keys on one cell, and the replaced key's door is open;
    the default keeps both keys (one USE there opens both doors)."""
    def key_cells(world):
        shared = replaced_open = locked_without_key = 0
        for i in range(world.num_envs):
            keys = world.keys(i)
            cells = [(x, y) for x, y, _ in keys]
            shared += len(cells) - len(set(cells))
            held = {d for _, _, d in keys}
            for d, (_, _, locked) in enumerate(world.doors(i)):
                locked_without_key += locked and d not in held
            replaced_open += int(world.n_keys[i]) - len(keys)
        return shared, replaced_open, locked_without_key

    last = MazeWorld(spec_from(lambda d: d["maze"].update(shared_key_cell="last")), 4000)
    both = MazeWorld(spec_from(), 4000)
    reset_all(last)
    reset_all(both)
    shared, replaced, orphan = key_cells(last)
    assert shared == 0 and replaced > 20 and orphan == 0
    for i in range(last.num_envs):  # a replaced key's door is open
        for k in range(int(last.n_keys[i])):
            if not last.key_alive[i, k]:
                assert not last.door_locked[i, last.key_door[i, k]]
    shared, replaced, orphan = key_cells(both)
    assert shared > 20 and replaced == 0 and orphan == 0
    with pytest.raises(WorldFileError, match="maze.shared_key_cell"):
        MazeWorld(spec_from(lambda d: d["maze"].update(shared_key_cell="first")), 1)


def test_world_file_names_a_shipped_variant_or_a_path(tmp_path):
    """``world_file="authors"`` is the package's maze_authors.toml; an unknown bare name lists the variants."""
    from sketchrl.worlds.registry import world_entry

    entry = world_entry("maze")
    assert entry.shipped_variants() == ("authors",)
    path = entry.resolve_world_file("authors")
    assert path.name == "maze_authors.toml" and path.parent == entry.world_file_path().parent
    assert entry.resolve_world_file(None) == entry.world_file_path()
    own = tmp_path / "mine.toml"
    own.write_text(entry.world_file_path().read_text())
    assert entry.resolve_world_file(str(own)) == own
    with pytest.raises(ValueError, match=r"ships no variant .*shipped: authors"):
        entry.resolve_world_file("author")
    with pytest.raises(ValueError, match="ships no variant"):
        make_world("maze", 1, "author")
