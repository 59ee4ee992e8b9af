"""Gymnasium views of the sketch layer and env registration (the worlds come from :mod:`sketchrl.worlds.registry`).

* ``gymnasium.make("sketchrl/Craft-v0", task="make plank")`` gives
  :class:`SketchEnv`, the N = 1 view of the batched env;
* ``gymnasium.make_vec("sketchrl/Craft-v0", num_envs=N)`` gives
  :class:`SketchVectorEnv`, the native batch (autoreset mode NEXT_STEP, the
  Gymnasium default: the step after an episode ends resets that copy and
  ignores its action).

Observations are ``{"features": float32 (F,), "task": int, "symbol": int}``:
the world's features, the task index and the current subtask-symbol index.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from sketchrl.sketch import MAX_STEPS, MAX_SUBTASK_STEPS, SketchVecEnv
from sketchrl.spec import WorldFileError, WorldSpec, load_world_spec
from sketchrl.worlds.base import World
from sketchrl.worlds.registry import register_gym_envs, world_entry


def world_class(name: str) -> type[World]:
    """The World class of a registered world (imported on first use)."""
    return world_entry(name).load_class()


def make_world(name: str, num_envs: int = 1, world_file: str | None = None, **kwargs: Any) -> World:
    """A batched world by name, from its registered world file or ``world_file``."""
    entry = world_entry(name)
    spec: WorldSpec = load_world_spec(entry.resolve_world_file(world_file), expected_name=name)
    return entry.load_class()(spec, num_envs, **kwargs)


def make_sketch_env(
    world: str,
    num_envs: int = 1,
    tasks: Sequence[str] | None = None,
    world_file: str | None = None,
    max_steps: int | None = None,
    max_subtask_steps: int | None = None,
    collapse_sketches: bool = False,
    **world_kwargs: Any,
) -> SketchVecEnv:
    """The native batched sketch env (what samplers use).

    Caps left None come from the world file's ``[world] max_steps`` /
    ``max_subtask_steps`` when it sets them, else 100 / 15 (the grid worlds').
    """
    w = make_world(world, num_envs, world_file, **world_kwargs)
    return SketchVecEnv(
        w, tasks,
        max_steps=_cap(w.spec, "max_steps", max_steps, MAX_STEPS),
        max_subtask_steps=_cap(w.spec, "max_subtask_steps", max_subtask_steps, MAX_SUBTASK_STEPS),
        collapse_sketches=collapse_sketches,
    )


def _cap(spec: WorldSpec, key: str, given: int | None, default: int) -> int:
    if given is not None:
        return given
    value = spec.raw["world"].get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise WorldFileError(spec.path, f"world.{key}", f"expected an integer >= 1, got {value!r}")
    return value


def _spaces(core: SketchVecEnv) -> tuple[gym.spaces.Dict, gym.Space]:
    obs = gym.spaces.Dict({
        "features": core.world.feature_space(),
        "task": gym.spaces.Discrete(core.num_tasks),
        "symbol": gym.spaces.Discrete(core.num_symbols),
    })
    if core.world.continuous:
        action = gym.spaces.Dict({"control": core.world.control_space(), "stop": gym.spaces.Discrete(2)})
    else:
        action = gym.spaces.Discrete(core.num_actions)
    return obs, action


class SketchEnv(gym.Env):
    """One environment executing sketches in a world (the N = 1 view of :class:`SketchVecEnv`).

    ``task``: a task name to play every episode; when None, each episode draws
    one of the world's tasks uniformly. ``options={"task": name}`` in
    :meth:`reset` switches the task from then on.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        world: str = "craft",
        task: str | None = None,
        render_mode: str | None = None,
        world_file: str | None = None,
        max_steps: int | None = None,
        max_subtask_steps: int | None = None,
        **world_kwargs: Any,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.world_name = world
        self.render_mode = render_mode
        self.core = make_sketch_env(world, 1, None if task is None else [task], world_file,
                                    max_steps, max_subtask_steps, **world_kwargs)
        self.observation_space, self.action_space = _spaces(self.core)
        self._features = np.zeros((1, self.core.world.feature_size), np.float32)
        self._one = np.ones(1, bool)

    def _obs(self) -> dict[str, Any]:
        self.core.write_features(self._features)
        return {
            "features": self._features[0].copy(),
            "task": int(self.core.task[0]),
            "symbol": int(self.core.symbols()[0]),
        }

    def _info(self) -> dict[str, Any]:
        task = self.core.spec.tasks[int(self.core.task[0])]
        return {"task_name": task.name, "sketch": task.sketch, "pointer": int(self.core.pointer[0])}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options and "task" in options:
            self.core.set_task_weights([options["task"]])
        self.core.reset(None if seed is None else [seed])
        return self._obs(), self._info()

    def step(self, action):
        if self.core.world.continuous:
            if not isinstance(action, dict):
                raise ValueError("cliff actions are a dict {'control': (A,) floats, 'stop': 0 or 1}")
            batch = {"control": np.asarray(action["control"], np.float64)[None], "stop": np.asarray([action["stop"]])}
        else:
            if np.ndim(action) != 0:
                raise ValueError(f"expected a single integer action, got {action!r}")
            batch = np.asarray([action])
        result = self.core.step(batch)
        info = self._info()
        info["forced_stop"] = bool(result.forced[0])
        info["acted_symbol"] = int(result.symbol[0])
        info["completed"] = bool(result.completed[0])  # the final STOP with the goal met
        obs = self._obs()
        reward = float(result.reward[0])
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        if hasattr(self.core.world, "reward_parts"):
            # the world's parts plus the sketch layer's goal reward (paid at the final STOP)
            parts = dict(self.core.world.reward_parts(0))
            paid = bool(result.completed[0])  # the final STOP with the goal met paid the goal reward
            parts["goal"] = float(self.core.world.goal_reward) if paid else 0.0
            final_stop = bool(result.stopped[0]) and terminated and not paid
            parts["failed_stop"] = float(self.core.world.failed_stop_reward) if final_stop else 0.0
            info["reward_parts"] = parts
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode == "ansi":
            return self.core.world.render_ansi(0) + "\n" + self.core.sketch_text(0)
        if self.render_mode == "rgb_array":
            return self.core.world.render_rgb(0)
        return None


class SketchVectorEnv(gym.vector.VectorEnv):
    """The native batch of N sketch envs behind Gymnasium's vector API.

    Autoreset mode NEXT_STEP. ``copy=False`` returns the features buffer itself
    (overwritten by the next step) to save the copy in tight loops.
    """

    metadata = {
        "render_modes": ["ansi", "rgb_array"],
        "autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        world: str = "craft",
        task: str | None = None,
        tasks: Sequence[str] | None = None,
        render_mode: str | None = None,
        world_file: str | None = None,
        copy: bool = True,
        max_steps: int | None = None,
        max_subtask_steps: int | None = None,
        **world_kwargs: Any,
    ):
        if task is not None and tasks is not None:
            raise ValueError("give task or tasks, not both")
        self.core = make_sketch_env(world, num_envs, [task] if task is not None else tasks, world_file,
                                    max_steps, max_subtask_steps, **world_kwargs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.copy = copy
        self.single_observation_space, self.single_action_space = _spaces(self.core)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._features = np.zeros((num_envs, self.core.world.feature_size), np.float32)
        self._needs_reset = np.zeros(num_envs, bool)
        self._active = np.ones(num_envs, bool)

    def _obs(self) -> dict[str, np.ndarray]:
        self.core.write_features(self._features)
        features = self._features.copy() if self.copy else self._features
        return {"features": features, "task": self.core.task.astype(np.int64),
                "symbol": self.core.symbols().astype(np.int64)}

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        if options and "task" in options:
            self.core.set_task_weights([options["task"]])
        self.core.reset(seed)
        self._needs_reset[:] = False
        return self._obs(), {}

    def set_task_weights(self, tasks: Sequence[str] | None, weights: Sequence[float] | None = None) -> None:
        self.core.set_task_weights(tasks, weights)

    def step(self, actions):
        pending = self._needs_reset
        np.logical_not(pending, out=self._active)
        result = self.core.step(actions, self._active)
        if pending.any():
            self.core.restart(pending)
        np.logical_or(result.terminated, result.truncated, out=self._needs_reset)
        info = {"forced_stop": result.forced.copy(), "acted_symbol": result.symbol.copy(),
                "completed": result.completed.copy()}
        return (self._obs(), result.reward.copy(), result.terminated.copy(), result.truncated.copy(), info)

    def render(self):
        if self.render_mode == "ansi":
            return [self.core.world.render_ansi(i) + "\n" + self.core.sketch_text(i) for i in range(self.num_envs)]
        if self.render_mode == "rgb_array":
            return [self.core.world.render_rgb(i) for i in range(self.num_envs)]
        return None


def register_envs() -> None:
    """Register ``sketchrl/<Name>-v0`` for every world of :mod:`sketchrl.worlds.registry`."""
    register_gym_envs()
