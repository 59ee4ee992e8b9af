"""The contract every world implements. Worlds know nothing of sketches.

A world holds ``num_envs`` copies of its state in arrays and steps them all at
once. The sketch layer (:mod:`sketchrl.sketch`) owns the sketch pointer, STOP,
caps and the sparse reward; it asks the world only to

* regenerate some copies for their (new) tasks, drawing from the per-copy
  random streams it is handed (:mod:`sketchrl.rng`);
* apply world actions to the copies that are acting this step;
* test each copy's task goal;
* write features.

Buffers a world returns (rewards, flags) are owned by the world and reused
on the next call; callers copy what they keep.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from sketchrl.spec import WorldSpec


class World(ABC):
    """``num_envs`` copies of one world, stepped together."""

    #: the world's name, as in its world file's ``[world] name``
    name: ClassVar[str]
    #: False: actions are integers, STOP is index ``len(action_names)``.
    #: True: actions are ``{"control": (N, A) float, "stop": (N,) int}``.
    continuous: ClassVar[bool] = False
    #: reward paid at the final STOP when the task's goal holds
    goal_reward: float = 1.0
    #: whether a *forced* final STOP (the subtask cap) with the goal met still pays ``goal_reward``
    goal_on_forced_stop: bool = True
    #: reward paid at a final STOP, chosen or forced, that does not complete the task
    failed_stop_reward: float = 0.0

    spec: WorldSpec
    num_envs: int
    #: names of the world's own actions (STOP excluded) for discrete worlds
    action_names: tuple[str, ...] = ()
    feature_size: int
    feature_low: float = -np.inf
    feature_high: float = np.inf
    #: upper bound on the nonzero features of one copy (0: no sparse features)
    max_active: int = 0

    def __init__(self, spec: WorldSpec, num_envs: int):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.spec = spec
        self.num_envs = int(num_envs)

    def bind_sketch_step(self, step: np.ndarray) -> None:
        """Called by the sketch layer with its (N,) pointer array (updated in place): the sketch step each copy
        executes. A world whose features describe the current step's part of the task (the cliff's
        ``segment`` features) keeps it; the others ignore it. Not called when sketches are collapsed."""
        return None

    # --- simulation -----------------------------------------------------
    @abstractmethod
    def reset(self, mask: np.ndarray, tasks: np.ndarray, states: np.ndarray) -> None:
        """Regenerate the copies where ``mask`` is true for ``tasks[i]``, drawing from ``states``."""

    @abstractmethod
    def step(self, actions: Any, acting: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply world actions where ``acting`` is true.

        Returns ``(reward, terminated)``, float32 and bool arrays of shape (N,):
        the world's own per-step reward (zero for craft and maze) and its own
        terminations (a fall in the cliff world). Copies not acting get 0/False.
        """

    @abstractmethod
    def goal_reached(self, tasks: np.ndarray) -> np.ndarray:
        """Bool (N,): whether each copy's goal for ``tasks[i]`` holds now."""

    @abstractmethod
    def write_features(self, out: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Write features of copies ``rows`` (all when None) into ``out`` (len(rows), F)."""

    def write_active(self, indices: np.ndarray, values: np.ndarray, counts: np.ndarray,
                     rows: np.ndarray | None = None) -> None:
        """Sparse features of copies ``rows`` (all when None).

        For row j: ``indices[j, :counts[j]]`` (int32, increasing) and
        ``values[j, :counts[j]]`` (float32) are the nonzero features; the rest is
        padding (index 0, value 0). ``indices``/``values`` are (M, max_active).
        """
        raise NotImplementedError(f"{type(self).__name__} has no sparse features")

    def checked_rows(self, rows: np.ndarray | None) -> np.ndarray:
        """``rows`` as int64 copy indices, checked (every copy, in order, when None)."""
        if rows is None:
            return np.arange(self.num_envs, dtype=np.int64)
        rows = np.asarray(rows)
        if rows.ndim != 1 or rows.dtype.kind not in "iu":
            raise ValueError(f"rows must be a 1-d integer array, got {rows.dtype} shape {rows.shape}")
        if rows.size and (rows.min() < 0 or rows.max() >= self.num_envs):
            raise ValueError(f"rows out of range [0, {self.num_envs}): {rows.min()}..{rows.max()}")
        return rows.astype(np.int64, copy=False)

    # --- spaces ---------------------------------------------------------
    def control_space(self) -> gym.Space:
        """The single-copy space of world actions (discrete: without STOP)."""
        return gym.spaces.Discrete(len(self.action_names))

    def feature_space(self) -> gym.spaces.Box:
        return gym.spaces.Box(self.feature_low, self.feature_high, (self.feature_size,), np.float32)

    # --- optional -------------------------------------------------------
    def render_ansi(self, i: int) -> str:
        """A readable text picture of copy ``i`` (grid, legend, inventory...)."""
        raise NotImplementedError(f"{type(self).__name__} has no ansi rendering")

    def render_rgb(self, i: int) -> np.ndarray:
        """An (H, W, 3) uint8 picture of copy ``i``."""
        raise NotImplementedError(f"{type(self).__name__} has no rgb rendering")
