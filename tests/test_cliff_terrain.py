"""The cliff world's ``terrain`` feature set: rays that see a corner as the end of a segment."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("mujoco")

from sketchrl.env import make_sketch_env, make_world  # noqa: E402
from sketchrl.spec import WorldFileError  # noqa: E402
from sketchrl.worlds.registry import world_entry  # noqa: E402

pytestmark = pytest.mark.mujoco

PROPRIO = 28
E, NE, N, NW, W, SW, S, SE = range(8)


def terrain_file(tmp_path, **lines):
    """The built-in world file with the terrain set and ``key = value`` lines of ``[cliff]`` replaced."""
    text = world_entry("cliff").world_file_path().read_text()
    for key, value in {"features": '"terrain"', **lines}.items():
        text, count = re.subn(rf"^{key} = .*$", f"{key} = {value}", text, flags=re.MULTILINE)
        assert count == 1, key
    path = tmp_path / "cliff_terrain.toml"
    path.write_text(text)
    return str(path)


def rays_at(world, i, xy):
    q = world.start_qpos.copy()
    q[:2] = xy
    q[2] = world.top + 0.55
    world.set_state(i, q)
    out = np.zeros((world.num_envs, world.feature_size), np.float32)
    world.write_features(out)
    return out[i, PROPRIO:]


def world_on(tmp_path, tasks, seed=3):
    w = make_world("cliff", len(tasks), world_file=terrain_file(tmp_path))
    names = [t.name for t in w.spec.tasks]
    w.reset(np.ones(len(tasks), bool), np.array([names.index(t) for t in tasks], np.int32),
            np.arange(len(tasks), dtype=np.uint64) + seed)
    return w


def test_rays_measure_the_straight_path_by_hand(tmp_path):
    w = world_on(tmp_path, ["path 0"])  # N
    assert w.feature_size == PROPRIO + 8
    length = float(w.lengths[0, 0])
    x, y = 0.3, 1.0
    r = rays_at(w, 0, (x, y))
    # the box spans x in [-1, 1], y in [-1, length + 1]; rays stop at its edge, capped at 4 m
    assert r[E] == pytest.approx(0.7, abs=1e-5)
    assert r[W] == pytest.approx(1.3, abs=1e-5)
    assert r[S] == pytest.approx(2.0, abs=1e-5)
    assert r[N] == pytest.approx(min(length + 1 - y, 4.0), abs=1e-5)
    assert r[NE] == pytest.approx(0.7 * np.sqrt(2), abs=1e-5)
    assert r[SW] == pytest.approx(min(1.3, 2.0) * np.sqrt(2), abs=1e-5)
    assert (rays_at(w, 0, (1.5, 1.0)) == 0).all()  # off the path's edge every ray is 0


def test_the_end_of_a_segment_at_a_corner_looks_like_the_end_of_a_path(tmp_path):
    w = world_on(tmp_path, ["path 0", "path 18"])  # N, and N E
    assert [t.sketch for t in w.spec.tasks if t.name == "path 18"][0][:2] == ("N", "E")
    offset = np.array([-0.4, 0.3])  # the same place relative to the end of the first segment
    goal = rays_at(w, 0, w.points[0, 1] + offset)
    corner = rays_at(w, 1, w.points[1, 1] + offset)
    # northwards, westwards and southwards the two look alike; only the way on (east) differs
    for r in (N, NW, W, SW):
        assert corner[r] == pytest.approx(goal[r], abs=1e-5)
    assert corner[E] == pytest.approx(min(1.4 + float(w.lengths[1, 1]), 4.0), abs=1e-5)
    assert goal[E] == pytest.approx(1.4, abs=1e-5)


def test_a_ray_runs_on_through_the_next_box(tmp_path):
    w = world_on(tmp_path, ["path 18"])  # N then E: from the corner square the east ray crosses into box 1
    corner = w.points[0, 1]
    r = rays_at(w, 0, corner + np.array([-0.5, 0.0]))
    assert r[E] == pytest.approx(min(0.5 + float(w.lengths[0, 1]) + 1.0, 4.0), abs=1e-5)
    assert r[S] == pytest.approx(min(float(w.lengths[0, 0]) + 1.0, 4.0), abs=1e-5)


def test_the_env_observes_the_terrain_set(tmp_path):
    env = make_sketch_env("cliff", 2, tasks=["path 18"], world_file=terrain_file(tmp_path))
    env.reset(seed=0)
    out = np.zeros((2, env.world.feature_size), np.float32)
    env.write_features(out)
    assert out.shape == (2, PROPRIO + 8)
    assert out[:, PROPRIO:].min() > 0.5  # the ant starts on the path, every ray runs on it


@pytest.mark.parametrize("key, value", [("features", '"rays"'), ("terrain_rays", "0"),
                                        ("terrain_range", "-1.0")])
def test_bad_terrain_settings_name_their_key(tmp_path, key, value):
    with pytest.raises(WorldFileError, match=f"cliff.{key}"):
        make_world("cliff", 1, world_file=terrain_file(tmp_path, **{key: value}))


# --- the segment set: the path set, told which segment the sketch is on -------------------------
def segment_env(tmp_path, tasks, features="segment", n=4):
    return make_sketch_env("cliff", n, tasks=tasks, world_file=terrain_file(tmp_path, features=f'"{features}"'))


def features_after_random_steps(env, steps=15, seed=0):
    env.reset(seed=seed)
    gen = np.random.default_rng(seed)
    out = np.zeros((env.num_envs, env.world.feature_size), np.float32)
    for _ in range(steps):
        env.step({"control": gen.uniform(-1, 1, (env.num_envs, 8)), "stop": np.zeros(env.num_envs, np.int64)})
    env.write_features(out)
    return out


def test_on_one_segment_paths_the_segment_set_is_the_path_set(tmp_path):
    tasks = ["path 0", "path 1", "path 2", "path 3"]
    a = features_after_random_steps(segment_env(tmp_path, tasks, "path"))
    b = features_after_random_steps(segment_env(tmp_path, tasks, "segment"))
    assert a.shape == b.shape == (4, 46)
    np.testing.assert_array_equal(a, b)


def test_the_segment_set_describes_the_pointers_segment_as_the_end_of_the_path(tmp_path):
    env = segment_env(tmp_path, ["path 18"], n=1)  # N then E
    env.reset(seed=2)
    w = env.world
    corner = w.points[0, 1]
    q = w.start_qpos.copy()
    q[:2] = corner + np.array([0.4, -0.3])  # on the corner square, nearer the E segment (0.3 m) than the N one
    q[2] = w.top + 0.55
    w.set_state(0, q)
    out = np.zeros((1, 46), np.float32)
    env.write_features(out)
    seg_dir, next_dir, lat, left, to_goal, on_end = out[0, 28:30], out[0, 30:32], out[0, 32], out[0, 33], out[0, 34], out[0, 45]
    c, s = out[0, 4], out[0, 5]
    north = np.array([s, c])  # world +y in the heading frame
    np.testing.assert_allclose(seg_dir, north, atol=1e-5)  # segment 0 (N), though E is nearer
    assert (next_dir == 0).all() and on_end == 1.0  # no next segment: its end square is where the path ends
    assert left == pytest.approx(0.3, abs=1e-5) and to_goal == pytest.approx(0.3, abs=1e-5)  # to the N segment's end
    assert lat == pytest.approx(-0.4, abs=1e-5)  # east of the N centre line: right, negative
    env.pointer[0] = 1  # the N subpolicy STOPped: now the E segment, from its start
    env.write_features(out)
    assert out[0, 33] == pytest.approx(w.lengths[0, 1] - 0.4, abs=1e-4) and out[0, 45] == 0.0
    assert out[0, 32] == pytest.approx(-0.3, abs=1e-5)  # south of the E centre line: right of east
    path = segment_env(tmp_path, ["path 18"], "path", n=1)  # the path set: the nearest segment, the whole path
    path.reset(seed=2)
    path.world.set_state(0, q)
    path.write_features(out)
    np.testing.assert_allclose(out[0, 28:30], [c, -s], atol=1e-5)  # the E segment (nearer), whatever the pointer


# --- progress_cap = "segment": walking past a corner pays after the STOP that hands over ---------
def capped_env(tmp_path, cap, tasks=("path 18",)):
    text = world_entry("cliff").world_file_path().read_text()
    text = text.replace("[cliff]\n", f'[cliff]\nprogress_cap = "{cap}"\n', 1)
    path = tmp_path / f"cliff_cap_{cap}.toml"
    path.write_text(text)
    return make_sketch_env("cliff", 1, tasks=list(tasks), world_file=str(path))


def place(env, xy):
    w = env.world
    q = w.start_qpos.copy()
    q[:2] = xy
    q[2] = w.top + 0.55
    w.set_state(0, q)


def progress_of_a_still_step(env):
    env.step({"control": np.zeros((1, 8)), "stop": np.zeros(1, np.int64)})
    return env.world.reward_parts(0)["progress"]


def test_the_segment_cap_pays_progress_past_the_corner_only_after_the_handover(tmp_path):
    env = capped_env(tmp_path, "segment")  # N then E
    env.reset(seed=2)
    w = env.world
    first, total = float(w.cum[0, 1]), float(w.cum[0, 2])
    place(env, w.points[0, 1] + np.array([1.5, 0.0]))  # 1.5 m along the E segment, beyond the corner band
    w.s[0] = first - 0.5  # the torso's arc length before the move: half a metre before the corner
    assert progress_of_a_still_step(env) == pytest.approx(0.5, abs=1e-6)  # counted up to the N segment's end
    assert w.s[0] == pytest.approx(first)
    assert progress_of_a_still_step(env) == pytest.approx(0.0, abs=1e-9)  # and no further while N is active
    env.pointer[0] = 1  # the N subpolicy STOPped: the E segment's progress is paid now
    paid = progress_of_a_still_step(env)
    assert 1.4 < paid < 1.6 and first + paid < total
    uncapped = capped_env(tmp_path, "none")
    uncapped.reset(seed=2)
    place(uncapped, uncapped.world.points[0, 1] + np.array([1.5, 0.0]))
    uncapped.world.s[0] = first - 0.5
    assert progress_of_a_still_step(uncapped) == pytest.approx(0.5 + paid, abs=0.05)  # all of it at once


def test_on_one_segment_paths_the_segment_cap_changes_nothing(tmp_path):
    tasks = ("path 0", "path 1", "path 2", "path 3")
    rewards = []
    for cap in ("none", "segment"):
        env = capped_env(tmp_path, cap, tasks)
        env.reset(seed=5)
        gen = np.random.default_rng(0)
        rewards.append([env.step({"control": gen.uniform(-1, 1, (1, 8)), "stop": np.zeros(1, np.int64)}).reward.copy()
                        for _ in range(20)])
    np.testing.assert_array_equal(rewards[0], rewards[1])


def test_a_bad_progress_cap_names_its_key(tmp_path):
    with pytest.raises(WorldFileError, match="cliff.progress_cap"):
        capped_env(tmp_path, "corner")
