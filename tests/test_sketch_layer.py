"""The sketch layer's rules, on a tiny world whose goal is 'counter >= need'."""

from __future__ import annotations

import numpy as np
import pytest

from sketchrl.sketch import SketchVecEnv
from sketchrl.spec import parse_world_spec
from sketchrl.worlds.base import World

SPEC_DATA = {
    "world": {"name": "count"},
    "tasks": [
        {"name": "one", "sketch": ["a"], "need": 1},
        {"name": "two", "sketch": ["a", "b"], "need": 2},
        {"name": "three", "sketch": ["b", "a", "c"], "need": 3},
    ],
}


class CountWorld(World):
    """Action 0 increments a counter, action 1 does nothing; features = [counter]."""

    name = "count"
    action_names = ("inc", "noop")
    feature_size = 1

    def __init__(self, spec, num_envs):
        super().__init__(spec, num_envs)
        self.counter = np.zeros(num_envs, np.int64)
        self.need = np.array([t.params["need"] for t in spec.tasks])
        self.zero_r = np.zeros(num_envs, np.float32)
        self.zero_t = np.zeros(num_envs, bool)

    def reset(self, mask, tasks, states):
        self.counter[mask] = 0

    def step(self, actions, acting):
        self.counter[acting & (actions == 0)] += 1
        return self.zero_r, self.zero_t

    def goal_reached(self, tasks):
        return self.counter >= self.need[tasks]

    def write_features(self, out, rows=None):
        rows = np.arange(self.num_envs) if rows is None else rows
        out[:, 0] = self.counter[rows]


def make(n=1, tasks=None, **kw):
    spec = parse_world_spec(SPEC_DATA, "count.toml")
    return SketchVecEnv(CountWorld(spec, n), tasks, **kw)


STOP = 2


def test_stop_advances_pointer_and_final_stop_pays_goal():
    env = make(tasks=["two"])
    env.reset(seed=0)
    assert env.symbols()[0] == env.spec.symbols.index("a")
    r = env.step(np.array([0]))
    assert (r.reward[0], r.terminated[0]) == (0.0, False)
    r = env.step(np.array([STOP]))
    assert env.pointer[0] == 1 and not r.terminated[0] and r.symbol[0] == env.spec.symbols.index("a")
    assert env.symbols()[0] == env.spec.symbols.index("b")
    env.step(np.array([0]))
    r = env.step(np.array([STOP]))
    assert r.terminated[0] and r.reward[0] == 1.0 and not r.truncated[0]


def test_final_stop_without_goal_pays_nothing():
    env = make(tasks=["two"])
    env.reset(seed=0)
    env.step(np.array([STOP]))
    r = env.step(np.array([STOP]))
    assert r.terminated[0] and r.reward[0] == 0.0


def test_forced_stop_after_subtask_cap_is_flagged():
    env = make(tasks=["two"], max_subtask_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        r = env.step(np.array([1]))
        assert not r.forced[0]
    r = env.step(np.array([0]))  # the 4th step in subtask 'a': STOP forced, the inc is not applied
    assert r.forced[0] and env.pointer[0] == 1 and env.world.counter[0] == 0


def test_own_stop_at_cap_is_not_flagged_forced():
    env = make(tasks=["two"], max_subtask_steps=2)
    env.reset(seed=0)
    env.step(np.array([1]))
    env.step(np.array([1]))
    r = env.step(np.array([STOP]))
    assert not r.forced[0] and env.pointer[0] == 1


def test_truncation_at_max_steps_is_not_termination():
    env = make(tasks=["three"], max_steps=100, max_subtask_steps=1000)
    env.reset(seed=0)
    for _ in range(99):
        r = env.step(np.array([1]))
        assert not r.truncated[0] and not r.terminated[0]
    r = env.step(np.array([1]))
    assert r.truncated[0] and not r.terminated[0] and env.t[0] == 100


def test_task_weights_draw_only_listed_tasks_in_proportion():
    env = make(n=4000, tasks=["one", "three"], weights=[1.0, 3.0])
    env.reset(seed=1)
    counts = np.bincount(env.task, minlength=3)
    assert counts[1] == 0
    assert abs(counts[2] / 4000 - 0.75) < 0.03


def test_same_seed_same_tasks_and_batch_matches_single():
    a, b = make(n=50), make(n=50)
    a.reset(seed=7)
    b.reset(seed=7)
    assert np.array_equal(a.task, b.task)
    singles = []
    for i in range(50):
        s = make(n=1)
        s.reset(seed=7 + i)
        singles.append(s.task[0])
    assert np.array_equal(a.task, singles)
    c = make(n=50)
    c.reset(seed=8)
    assert not np.array_equal(a.task, c.task)


def test_inactive_copies_do_not_move():
    env = make(n=2, tasks=["one"])
    env.reset(seed=0)
    r = env.step(np.array([0, 0]), active=np.array([True, False]))
    assert env.t.tolist() == [1, 0] and env.world.counter.tolist() == [1, 0]
    assert not r.terminated[1]


@pytest.mark.parametrize(
    "actions, message",
    [
        (np.array([0, 3]), "out of range"),
        (np.array([-1, 0]), "out of range"),
        (np.array([0]), "shape"),
        (np.array([[0, 0]]), "shape"),
        (np.array([0.5, 1.0]), "integers"),
    ],
)
def test_bad_actions_are_rejected_with_clear_errors(actions, message):
    env = make(n=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(actions)


def test_bad_task_weights_rejected():
    env = make(n=2)
    with pytest.raises(ValueError, match="weights"):
        env.set_task_weights(["one", "two"], [1.0, -1.0])
    with pytest.raises(KeyError, match="unknown task 'nope'"):
        env.set_task_weights(["nope"])


def test_collapsed_sketches_have_one_symbol_per_task():
    env = make(n=1, tasks=["three"], collapse_sketches=True, max_subtask_steps=100)
    env.reset(seed=0)
    assert env.symbol_names == ("one", "two", "three")
    assert env.symbols()[0] == 2
    for _ in range(3):
        env.step(np.array([0]))
    r = env.step(np.array([STOP]))
    assert r.terminated[0] and r.reward[0] == 1.0
