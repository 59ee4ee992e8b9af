"""Env-steps/s of the maze world through Gymnasium's make_vec (the native batch).

Usage: python benchmarks/maze_speed.py [--num-envs 1000] [--steps 300] [--seed 0]

Each step writes the features of all N copies and returns copies of the
observation arrays (``copy=True``, the default). Two action mixes: uniform
over the 5 world actions + STOP (episodes end often, so resets are included)
and world actions only (episodes end by the forced stops of the subtask cap).
Prints the best of 3 timed runs of ``--steps`` batched steps each.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import sketchrl  # noqa: F401  (registers sketchrl/Maze-v0)


def measure(num_envs: int, steps: int, seed: int, num_actions: int) -> float:
    env = gym.make_vec("sketchrl/Maze-v0", num_envs=num_envs)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, num_actions, (steps, num_envs))
    for t in range(min(20, steps)):  # warm-up (numba kernels load from the cache)
        env.step(actions[t])
    best = 0.0
    for _ in range(3):
        start = time.perf_counter()
        for t in range(steps):
            env.step(actions[t])
        best = max(best, num_envs * steps / (time.perf_counter() - start))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    stop = gym.make("sketchrl/Maze-v0").action_space.n  # world actions + STOP
    for label, n_actions in (("uniform over world actions + STOP", stop), ("world actions only", stop - 1)):
        sps = measure(args.num_envs, args.steps, args.seed, n_actions)
        print(f"maze make_vec N={args.num_envs}: {sps:,.0f} env-steps/s ({label}; best of 3 x {args.steps} steps)")


if __name__ == "__main__":
    main()
