"""The STOP trap fixed by the reward (issue 12): on the goal tile, stopping beats waiting for the forced STOP."""

from __future__ import annotations

import os

import numpy as np
import pytest

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("mujoco")

from sketchrl.env import make_sketch_env  # noqa: E402

pytestmark = pytest.mark.mujoco

CAP = 40  # max_subtask_steps: the forced STOP comes after 40 steps of waiting
OLD = {"goal_step_reward": 0.05, "goal_on_forced_stop": True}  # the pre-issue-12 reward


def on_the_goal_tile(**world_kw):
    env = make_sketch_env("cliff", 2, tasks=["path 0"], max_subtask_steps=CAP, **world_kw)
    env.reset(seed=1)
    w = env.world
    for i in range(2):  # settle the ant at the centre of its goal tile
        q = w.start_qpos.copy()
        q[:2] = w.path_points(i)[-1]
        q[2] = w.top + 0.55
        w.set_state(i, q)
    assert w.goal_reached(env.task).all()
    return env


def returns(env, gamma=0.99):
    """Copy 0 STOPs at once, copy 1 stands still until the forced STOP: (undiscounted, discounted) returns."""
    total = np.zeros(2)
    disc = np.zeros(2)
    done = np.zeros(2, bool)
    completed = np.zeros(2, bool)
    for t in range(CAP + 2):
        stop = np.array([1, 0])
        r = env.step({"control": np.zeros((2, 8)), "stop": stop}, ~done)
        total += np.where(done, 0, r.reward)
        disc += np.where(done, 0, gamma ** t * r.reward)
        completed |= r.completed & ~done
        done |= r.terminated | r.truncated
        if done.all():
            break
    assert done.all()
    return total, disc, completed


def test_old_reward_pays_for_waiting_on_the_tile():
    total, disc, completed = returns(on_the_goal_tile(**OLD))
    assert completed.all()
    assert total[1] > total[0] + 1.5  # 40 steps of alive bonus on top of the same goal reward
    assert disc[1] > disc[0]


def test_world_file_reward_makes_stopping_on_the_tile_best():
    env = on_the_goal_tile()
    assert env.world.goal_step_reward < 0 and not env.world.goal_on_forced_stop
    total, disc, completed = returns(env)
    assert completed.tolist() == [True, False]  # the forced STOP neither pays the goal nor completes
    assert total[0] == pytest.approx(env.world.goal_reward, abs=0.05)
    assert total[1] < 0 and disc[1] < disc[0] - env.world.goal_reward


def test_stop_trap_settings_are_checked(tmp_path):
    from sketchrl.spec import WorldFileError
    from sketchrl.worlds.registry import world_entry

    text = world_entry("cliff").world_file_path().read_text()
    for old, new in (("goal_on_forced_stop = false", 'goal_on_forced_stop = "no"'),
                     ("goal_step_reward = -0.05", 'goal_step_reward = "cost"')):
        bad = tmp_path / "cliff.toml"
        bad.write_text(text.replace(old, new))
        with pytest.raises(WorldFileError, match=old.split()[0]):
            make_sketch_env("cliff", 1, world_file=str(bad))


def test_gymnasium_info_reports_completion_and_the_paid_goal():
    from sketchrl.env import SketchEnv

    env = SketchEnv("cliff", task="path 0", max_subtask_steps=CAP)
    env.reset(seed=1)
    w = env.core.world
    q = w.start_qpos.copy()
    q[:2] = w.path_points(0)[-1]
    q[2] = w.top + 0.55
    w.set_state(0, q)
    _, reward, terminated, _, info = env.step({"control": np.zeros(8), "stop": 1})
    assert terminated and info["completed"] and info["reward_parts"]["goal"] == w.goal_reward
    assert reward == pytest.approx(sum(info["reward_parts"].values()))


def off_the_goal_tile(**world_kw):
    env = make_sketch_env("cliff", 2, tasks=["path 0"], max_subtask_steps=CAP, **world_kw)
    env.reset(seed=1)
    assert not env.world.goal_reached(env.task).any()  # every episode starts a segment away from its goal
    return env


@pytest.mark.parametrize("penalty", [0.0, -1.0])
def test_a_final_stop_off_the_goal_pays_the_failed_stop_reward(penalty):
    env = off_the_goal_tile(failed_stop_reward=penalty)
    r = env.step({"control": np.zeros((2, 8)), "stop": np.array([1, 0])})
    assert r.terminated.tolist() == [True, False] and not r.completed.any()
    assert r.reward[0] == pytest.approx(penalty)  # a STOP step moves nothing: the penalty is all it pays
    # the forced final STOP off the goal pays it too: no way to end an episode off the goal for free
    total = 0.0
    for _ in range(CAP + 1):
        r = env.step({"control": np.zeros((2, 8)), "stop": np.array([0, 0])}, np.array([False, True]))
        total = r.reward[1]
        if r.terminated[1]:
            break
    assert r.terminated[1] and r.forced[1] and not r.completed[1]
    assert total == pytest.approx(penalty, abs=0.05)  # the last (STOP) step: the penalty (+ no world reward)


def test_the_gymnasium_env_reports_the_failed_stop_part():
    import gymnasium as gym

    import sketchrl  # noqa: F401 (registers the envs)

    env = gym.make("sketchrl/Cliff-v0", task="path 0", failed_stop_reward=-1.0)
    env.reset(seed=3)
    _, reward, terminated, _, info = env.step({"control": np.zeros(8, np.float32), "stop": 1})
    assert terminated and not info["completed"]
    assert info["reward_parts"]["failed_stop"] == -1.0
    assert sum(info["reward_parts"].values()) == pytest.approx(reward)


def test_goal_max_speed_counts_the_goal_only_for_a_slow_ant(tmp_path):
    from sketchrl.spec import WorldFileError
    from sketchrl.worlds.registry import world_entry

    text = world_entry("cliff").world_file_path().read_text()
    path = tmp_path / "slow.toml"
    path.write_text(text.replace('features = "path"', 'features = "path"\ngoal_max_speed = 1.0'))
    env = make_sketch_env("cliff", 2, tasks=["path 0"], world_file=str(path))
    env.reset(seed=1)
    w = env.world
    for i, vx in enumerate((0.8, 1.2)):  # horizontal speed 0.8 and 1.2 m/s over the goal tile
        q = w.start_qpos.copy()
        q[:2] = w.path_points(i)[-1]
        q[2] = w.top + 0.55
        v = np.zeros(w.nv)
        v[0] = vx
        w.set_state(i, q, v)
    assert w.goal_reached(env.task).tolist() == [True, False]
    r = env.step({"control": np.zeros((2, 8)), "stop": np.array([1, 1])})  # both STOP: only the slow one completes
    assert r.completed.tolist() == [True, False]
    path.write_text(text.replace('features = "path"', 'features = "path"\ngoal_max_speed = 0'))
    with pytest.raises(WorldFileError, match="cliff.goal_max_speed"):
        make_sketch_env("cliff", 1, world_file=str(path))
