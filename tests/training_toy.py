"""A tiny world for the trainer's tests: a corridor whose tasks are visits to its ends.

Positions 0 .. W-1; actions left/right; a task's ``ends`` lists the ends to reach
in order ("L" = 0, "R" = W-1), its sketch names the same moves. Features: the
position one-hot, the task progress (ends reached / 2) and a constant 1, both
dense and sparse (``max_active = 3``).
"""

from __future__ import annotations

import numpy as np

from sketchrl import rng
from sketchrl.spec import parse_world_spec
from sketchrl.worlds.base import World

WIDTH = 11

SPEC_DATA = {
    "world": {"name": "corridor"},
    "tasks": [
        {"name": "left", "sketch": ["go left"], "ends": "L"},
        {"name": "right", "sketch": ["go right"], "ends": "R"},
        {"name": "left right", "sketch": ["go left", "go right"], "ends": "LR"},
        {"name": "right left", "sketch": ["go right", "go left"], "ends": "RL"},
    ],
}


class CorridorWorld(World):
    name = "corridor"
    action_names = ("left", "right")
    feature_size = WIDTH + 2
    max_active = 3

    def __init__(self, spec, num_envs):
        super().__init__(spec, num_envs)
        n = num_envs
        self.pos = np.zeros(n, np.int64)
        self.progress = np.zeros(n, np.int64)
        self.task = np.zeros(n, np.int64)
        ends = [t.params["ends"] for t in spec.tasks]
        self.targets = np.full((len(ends), 2), -1, np.int64)
        for i, e in enumerate(ends):
            for k, c in enumerate(e):
                self.targets[i, k] = 0 if c == "L" else WIDTH - 1
        self.need = np.array([len(e) for e in ends])
        self._r = np.zeros(n, np.float32)
        self._t = np.zeros(n, bool)

    def reset(self, mask, tasks, states):
        for i in np.flatnonzero(mask):
            self.pos[i] = 2 + rng.next_int(states, i, WIDTH - 4)
            self.progress[i] = 0
            self.task[i] = tasks[i]

    def step(self, actions, acting):
        move = np.where(actions == 0, -1, 1)
        self.pos[:] = np.clip(self.pos + np.where(acting, move, 0), 0, WIDTH - 1)
        p = np.minimum(self.progress, 1)
        target = self.targets[self.task, p]
        hit = acting & (self.progress < self.need[self.task]) & (self.pos == target)
        self.progress[hit] += 1
        return self._r, self._t

    def goal_reached(self, tasks):
        return self.progress >= self.need[tasks]

    def write_features(self, out, rows=None):
        rows = np.arange(self.num_envs) if rows is None else rows
        out[:] = 0
        out[np.arange(len(rows)), self.pos[rows]] = 1
        out[:, WIDTH] = self.progress[rows] / 2
        out[:, WIDTH + 1] = 1

    def write_active(self, indices, values, counts, rows=None):
        rows = np.arange(self.num_envs) if rows is None else rows
        indices[:] = 0
        values[:] = 0
        indices[:, 0] = self.pos[rows]
        values[:, 0] = 1
        prog = self.progress[rows]
        has = prog > 0
        indices[:, 1] = np.where(has, WIDTH, WIDTH + 1)
        values[:, 1] = np.where(has, prog / 2, 1)
        indices[:, 2] = np.where(has, WIDTH + 1, 0)
        values[:, 2] = np.where(has, 1, 0)
        counts[:] = np.where(has, 3, 2)


def toy_spec():
    return parse_world_spec(SPEC_DATA, "corridor.toml")


def toy_toml() -> str:
    lines = ['[world]', 'name = "corridor"', '']
    for t in SPEC_DATA["tasks"]:
        sketch = ", ".join(f'"{s}"' for s in t["sketch"])
        lines += ["[[tasks]]", f'name = "{t["name"]}"', f"sketch = [{sketch}]", f'ends = "{t["ends"]}"', ""]
    return "\n".join(lines)


def register(monkeypatch, tmp_path):
    """Make ``--world corridor --world-file <tmp>/corridor.toml`` work; returns the world file."""
    from sketchrl import env
    monkeypatch.setitem(env.WORLDS, "corridor", "training_toy:CorridorWorld")
    path = tmp_path / "corridor.toml"
    path.write_text(toy_toml())
    return path
