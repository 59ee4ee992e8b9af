"""The sketch layer: written once, serves every world.

For each of N environment copies it keeps the task, the sketch pointer, the
steps spent in the current subtask and the episode length, and it applies the
rules of policy sketches (docs/paper.md section 2):

* the action space is the world's actions plus STOP;
* STOP advances the pointer; STOP on the last symbol ends the episode, paying
  ``world.goal_reward`` if the task's goal holds (plus any world reward);
* after ``max_subtask_steps`` steps inside one subtask, STOP is forced (the
  step's ``forced`` flag is set so learners can leave that choice out);
* after ``max_steps`` steps in all the episode is truncated (not terminated);
* every new episode draws its task from a task list with given weights.

:class:`SketchVecEnv` is the native batched API the sampler uses; the
Gymnasium adapters in :mod:`sketchrl.env` are views of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np

from sketchrl import rng
from sketchrl.worlds.base import World

MAX_STEPS = 100
MAX_SUBTASK_STEPS = 15


@nb.njit(cache=True, nogil=True)
def _begin(stop_requested, active, sub_steps, max_sub, is_stop, forced, acting):
    for i in range(stop_requested.shape[0]):
        if not active[i]:
            is_stop[i] = False
            forced[i] = False
            acting[i] = False
            continue
        f = sub_steps[i] >= max_sub
        s = f or stop_requested[i] != 0
        forced[i] = f and stop_requested[i] == 0
        is_stop[i] = s
        acting[i] = not s


@nb.njit(cache=True, nogil=True)
def _end(active, is_stop, world_reward, world_terminated, goal, goal_reward, task, pointer,
         sub_steps, t, lengths, max_steps, reward, terminated, truncated, completed, forced, pay_forced,
         failed_stop_reward):
    for i in range(active.shape[0]):
        completed[i] = False
        if not active[i]:
            reward[i] = 0.0
            terminated[i] = False
            truncated[i] = False
            continue
        t[i] += 1
        r = world_reward[i]
        term = world_terminated[i]
        if is_stop[i]:
            pointer[i] += 1
            sub_steps[i] = 0
            if pointer[i] >= lengths[task[i]]:
                term = True
                if goal[i] and (pay_forced or not forced[i]):
                    r += goal_reward
                    completed[i] = True
                else:
                    r += failed_stop_reward
        else:
            sub_steps[i] += 1
        reward[i] = r
        terminated[i] = term
        truncated[i] = (not term) and t[i] >= max_steps


@nb.njit(cache=True, nogil=True)
def _restart(mask, cumulative, states, task, pointer, sub_steps, t):
    for i in range(mask.shape[0]):
        if mask[i]:
            task[i] = rng.next_choice(states, i, cumulative)
            pointer[i] = 0
            sub_steps[i] = 0
            t[i] = 0


@nb.njit(cache=True, nogil=True)
def _symbols(task, pointer, table, lengths, out):
    for i in range(task.shape[0]):
        p = pointer[i]
        last = lengths[task[i]] - 1
        out[i] = table[task[i], p if p <= last else last]


@dataclass
class StepResult:
    """What one batched step produced (arrays of shape (N,), owned by the env)."""

    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    #: True where this step's STOP was forced by the subtask cap
    forced: np.ndarray
    #: the symbol each copy acted under (before the step advanced the pointer)
    symbol: np.ndarray
    #: True where this step was the final STOP (chosen or forced) with the task's
    #: goal met, i.e. where the goal reward was paid: the episode completed its
    #: task (the completion curriculum reads it). A world with
    #: ``goal_on_forced_stop = False`` pays (and completes) only on a chosen STOP;
    #: a final STOP that does not complete pays the world's ``failed_stop_reward``
    #: (default 0; the cliff's world file sets it).
    completed: np.ndarray | None = None
    #: True where this step was a STOP (chosen or forced)
    stopped: np.ndarray | None = None


class SketchVecEnv:
    """N copies of a world executing sketches, stepped together.

    Parameters
    ----------
    world:
        The batched world (its ``num_envs`` is N).
    tasks:
        Names of the tasks episodes are drawn from (default: all tasks).
    weights:
        Relative draw weights of ``tasks`` (default uniform); change them any
        time with :meth:`set_task_weights` (the curriculum does).
    """

    def __init__(
        self,
        world: World,
        tasks: Sequence[str] | None = None,
        weights: Sequence[float] | None = None,
        max_steps: int = MAX_STEPS,
        max_subtask_steps: int = MAX_SUBTASK_STEPS,
        collapse_sketches: bool = False,
    ):
        """``collapse_sketches``: every task's sketch becomes one symbol, the task
        itself (the independent baseline: one policy per task)."""
        if max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        if max_subtask_steps < 1:
            raise ValueError(f"max_subtask_steps must be >= 1, got {max_subtask_steps}")
        self.world = world
        self.spec = world.spec
        self.num_envs = n = world.num_envs
        self.max_steps = int(max_steps)
        self.max_subtask_steps = int(max_subtask_steps)
        self.num_tasks = len(self.spec.tasks)
        self.collapse_sketches = collapse_sketches
        if collapse_sketches:
            self.symbol_names = self.spec.task_names
            self.sketch_table = np.arange(self.num_tasks, dtype=np.int32)[:, None]
            self.sketch_lengths = np.ones(self.num_tasks, np.int32)
        else:
            self.symbol_names = self.spec.symbols
            self.sketch_table, self.sketch_lengths = self.spec.sketch_table()
        self.num_symbols = len(self.symbol_names)
        self.stop_action = len(world.action_names)
        self.num_actions = self.stop_action + 1

        self.task = np.zeros(n, np.int32)
        self.pointer = np.zeros(n, np.int32)
        if not collapse_sketches:
            world.bind_sketch_step(self.pointer)
        self.sub_steps = np.zeros(n, np.int32)
        self.t = np.zeros(n, np.int32)
        self.states = rng.seed_states(np.arange(n))
        self._cumulative = np.zeros(self.num_tasks, np.float64)
        self.set_task_weights(tasks, weights)

        self._all = np.ones(n, bool)
        self._stop_requested = np.zeros(n, bool)
        self._is_stop = np.zeros(n, bool)
        self._forced = np.zeros(n, bool)
        self._acting = np.zeros(n, bool)
        self._reward = np.zeros(n, np.float32)
        self._terminated = np.zeros(n, bool)
        self._truncated = np.zeros(n, bool)
        self._completed = np.zeros(n, bool)
        self._symbol_before = np.zeros(n, np.int32)
        self._symbol = np.zeros(n, np.int32)
        self._has_reset = False

    # --- task distribution ---------------------------------------------
    def set_task_weights(self, tasks: Sequence[str] | None = None, weights: Sequence[float] | None = None) -> None:
        """Draw future episodes' tasks from ``tasks`` with probabilities proportional to ``weights``."""
        idx = self.spec.task_indices(tasks)
        if len(idx) == 0:
            raise ValueError("the task list is empty")
        w = np.ones(len(idx)) if weights is None else np.asarray(weights, dtype=np.float64)
        if w.shape != idx.shape:
            raise ValueError(f"got {w.shape[0] if w.ndim else 'scalar'} weights for {len(idx)} tasks")
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(f"task weights must be finite, >= 0 and not all 0, got {w.tolist()}")
        full = np.zeros(self.num_tasks)
        np.add.at(full, idx, w)
        self._cumulative[:] = np.cumsum(full)
        self.task_probabilities = full / full.sum()

    # --- episodes --------------------------------------------------------
    def seed(self, seeds: Sequence[int] | np.ndarray) -> None:
        """Seed copy i's stream with ``seeds[i]``."""
        seeds = np.asarray(seeds)
        if seeds.shape != (self.num_envs,):
            raise ValueError(f"expected {self.num_envs} seeds, got shape {seeds.shape}")
        self.states[:] = rng.seed_states(seeds)

    def reset(self, seed: int | Sequence[int] | None = None) -> None:
        """Start a new episode in every copy; ``seed`` seeds copy i with ``seed + i`` (or ``seed[i]``)."""
        if seed is not None:
            self.seed(np.asarray(seed) if np.ndim(seed) else int(seed) + np.arange(self.num_envs))
        elif not self._has_reset:
            self.seed(rng.fresh_seeds(np.random.default_rng(), self.num_envs))
        self.restart(self._all)
        self._has_reset = True

    def restart(self, mask: np.ndarray) -> None:
        """Start a new episode (new task, new world) in the copies where ``mask`` is true."""
        _restart(mask, self._cumulative, self.states, self.task, self.pointer, self.sub_steps, self.t)
        self.world.reset(mask, self.task, self.states)

    def symbols(self) -> np.ndarray:
        """The current subtask symbol of every copy (int32, owned by the env)."""
        _symbols(self.task, self.pointer, self.sketch_table, self.sketch_lengths, self._symbol)
        return self._symbol

    def step(self, actions, active: np.ndarray | None = None) -> StepResult:
        """Step the copies where ``active`` (default all); finished copies stay finished.

        Discrete worlds take an int array (N,) with STOP = ``stop_action``;
        continuous worlds take ``{"control": (N, A), "stop": (N,)}``.
        """
        if not self._has_reset:
            raise RuntimeError("call reset() before step()")
        active = self._all if active is None else active
        n = self.num_envs
        _symbols(self.task, self.pointer, self.sketch_table, self.sketch_lengths, self._symbol_before)
        if self.world.continuous:
            stop = self._check_continuous(actions)
            world_actions = actions["control"]
        else:
            world_actions = self._check_discrete(actions, n)
            stop = np.equal(world_actions, self.stop_action, out=self._stop_requested)
        _begin(stop, active, self.sub_steps, self.max_subtask_steps, self._is_stop, self._forced, self._acting)
        world_reward, world_terminated = self.world.step(world_actions, self._acting)
        goal = self.world.goal_reached(self.task)
        _end(active, self._is_stop, world_reward, world_terminated, goal, float(self.world.goal_reward),
             self.task, self.pointer, self.sub_steps, self.t, self.sketch_lengths, self.max_steps,
             self._reward, self._terminated, self._truncated, self._completed, self._forced,
             bool(self.world.goal_on_forced_stop), float(self.world.failed_stop_reward))
        return StepResult(self._reward, self._terminated, self._truncated, self._forced, self._symbol_before,
                          self._completed, self._is_stop)

    def write_features(self, out: np.ndarray, rows: np.ndarray | None = None) -> None:
        self.world.write_features(out, rows)

    # --- checks -----------------------------------------------------------
    def _check_discrete(self, actions, n: int) -> np.ndarray:
        a = np.asarray(actions)
        if a.shape != (n,):
            raise ValueError(f"expected an action batch of shape ({n},), got shape {a.shape}")
        if a.dtype.kind not in "iu":
            if a.dtype.kind == "f" and np.all(a == np.floor(a)):
                a = a.astype(np.int64)
            else:
                raise ValueError(f"actions must be integers, got dtype {a.dtype}")
        lo, hi = a.min(), a.max()
        if lo < 0 or hi > self.stop_action:
            bad = int(lo if lo < 0 else hi)
            names = ", ".join(f"{i}={name}" for i, name in enumerate((*self.world.action_names, "STOP")))
            raise ValueError(f"action {bad} out of range [0, {self.stop_action}] ({names})")
        return a

    def _check_continuous(self, actions) -> np.ndarray:
        n = self.num_envs
        if not isinstance(actions, dict) or "control" not in actions or "stop" not in actions:
            raise ValueError("continuous actions are a dict with keys 'control' (N, A) and 'stop' (N,)")
        space = self.world.control_space()
        control = np.asarray(actions["control"])
        if control.shape != (n, *space.shape):
            raise ValueError(f"expected control of shape {(n, *space.shape)}, got {control.shape}")
        stop = np.asarray(actions["stop"])
        if stop.shape != (n,):
            raise ValueError(f"expected stop of shape ({n},), got {stop.shape}")
        if np.any((stop != 0) & (stop != 1)):
            raise ValueError(f"stop flags must be 0 or 1, got {np.unique(stop).tolist()}")
        return stop

    # --- rendering ----------------------------------------------------------
    def sketch_text(self, i: int) -> str:
        """The sketch of copy ``i`` with its current step marked."""
        task = self.spec.tasks[int(self.task[i])]
        parts = []
        sketch = (task.name,) if self.collapse_sketches else task.sketch
        for k, symbol in enumerate(sketch):
            if k < self.pointer[i]:
                parts.append(f"[x] {symbol}")
            elif k == self.pointer[i]:
                parts.append(f"[>] {symbol}")
            else:
                parts.append(f"[ ] {symbol}")
        return (f"task: {task.name}   step {self.t[i]}/{self.max_steps}   "
                f"subtask step {self.sub_steps[i]}/{self.max_subtask_steps}\nsketch: " + "  ".join(parts))
