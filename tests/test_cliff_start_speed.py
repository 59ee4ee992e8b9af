"""The cliff world's ``start_speed``: a push at reset, so a skill learns to start from a moving ant."""

from __future__ import annotations

import os

import numpy as np
import pytest

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("mujoco")

from sketchrl.env import make_world  # noqa: E402
from sketchrl.spec import WorldFileError  # noqa: E402
from sketchrl.worlds.registry import world_entry  # noqa: E402

pytestmark = pytest.mark.mujoco

N_COPIES = 48


def world_with(tmp_path, line: str | None):
    text = world_entry("cliff").world_file_path().read_text()
    if line is not None:
        text = text.replace("[cliff]\n", f"[cliff]\n{line}\n", 1)
    path = tmp_path / f"cliff_{abs(hash(line))}.toml"
    path.write_text(text)
    w = make_world("cliff", N_COPIES, world_file=str(path))
    tasks = np.arange(N_COPIES, dtype=np.int32) % 8  # paths 0-7: every first direction, one and two segments
    w.reset(np.ones(N_COPIES, bool), tasks, np.arange(N_COPIES, dtype=np.uint64) + 11)
    return w


def test_the_push_is_at_most_start_speed_and_within_90_degrees_of_the_first_segment(tmp_path):
    still, pushed = world_with(tmp_path, None), world_with(tmp_path, "start_speed = 3.0")
    # the push is drawn after every other draw: same paths, same pose, same noise
    np.testing.assert_array_equal(still.points, pushed.points)
    np.testing.assert_array_equal(still.qpos, pushed.qpos)
    np.testing.assert_array_equal(still.qvel[:, 2:], pushed.qvel[:, 2:])
    push = pushed.qvel[:, :2] - still.qvel[:, :2]
    speed = np.linalg.norm(push, axis=1)
    assert speed.max() <= 3.0 + 1e-12
    assert speed.max() > 2.0 and speed.min() < 1.0  # spread over U(0, 3)
    along = np.einsum("ij,ij->i", push, pushed.dirs[:, 0]) / speed
    assert (along >= -1e-9).all()  # never against the first segment
    assert along.min() < 0.3 and along.max() > 0.95  # sideways and straight on both occur


def test_no_push_is_the_default(tmp_path):
    default, zero = world_with(tmp_path, None), world_with(tmp_path, "start_speed = 0")
    np.testing.assert_array_equal(default.state, zero.state)
    assert np.abs(default.qvel[:, :2]).max() < 0.5  # only Ant-v5's noise, 0.1 * N(0, 1)


@pytest.mark.parametrize("value", ["-1.0", '"fast"', "true"])
def test_a_bad_start_speed_names_its_key(tmp_path, value):
    with pytest.raises(WorldFileError, match="cliff.start_speed"):
        world_with(tmp_path, f"start_speed = {value}")
