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
