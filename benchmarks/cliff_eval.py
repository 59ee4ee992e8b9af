"""Evaluate a cliff run's checkpoint: per task, the share of paths completed, falls and progress.

    .venv/bin/python benchmarks/cliff_eval.py runs/<run> [--tasks "path 0" ...] [--episodes 50] [--greedy] [--world-file F]
    .venv/bin/python benchmarks/cliff_eval.py --random [--tasks ...]   # uniform random torques, no STOP

A path is completed when the episode ends with the final STOP (chosen or
forced) while the torso is on the goal tile -- the event the sketch layer pays
the goal reward for. ``stopped`` is the share of episodes that ended by a final
STOP off the goal tile without a fall (the bail-out of docs/cliff.md); with
``completed`` and ``fell`` it leaves the episodes cut by the step cap.
``progress`` is the share of the path's length covered (the torso's arc length
at the end of the episode / the path's length).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os

import numpy as np
import torch

os.environ.setdefault("MUJOCO_GL", "egl")

from sketchrl.agents.base import ObsBatch  # noqa: E402
from sketchrl.env import make_sketch_env  # noqa: E402
from sketchrl.sketch import SketchVecEnv  # noqa: E402
from sketchrl.training.evaluate import choose, restart_within_budget  # noqa: E402
from sketchrl.training.sampler import env_seeds  # noqa: E402


def run_episodes(env: SketchVecEnv, policy, episodes: int, seed: int) -> dict[str, float]:
    """``episodes`` episodes per copy-batch of the env's current task distribution."""
    n = env.num_envs
    env.reset(seed=env_seeds(seed, 0, n))
    feats = np.zeros((n, env.world.feature_size), np.float32)
    active = np.ones(n, bool)
    started = n
    stats = {"completed": 0, "fell": 0, "stopped": 0, "episodes": 0, "reward": 0.0, "progress": 0.0, "length": 0}
    ep_reward = np.zeros(n)
    while active.any():
        env.write_features(feats)
        action = policy(env, feats)
        res = env.step(action, active)
        ep_reward += res.reward
        done = active & (res.terminated | res.truncated)
        if not done.any():
            continue
        w = env.world
        goal = w.goal_reached(env.task)
        final = env.pointer >= env.sketch_lengths[env.task]
        for i in np.flatnonzero(done):
            stats["episodes"] += 1
            final_stop = res.terminated[i] and final[i]
            fell = w.parts[i, 3] != 0
            stats["completed"] += int(final_stop and goal[i])
            stats["fell"] += int(fell)
            stats["stopped"] += int(final_stop and not goal[i] and not fell)
            stats["reward"] += float(ep_reward[i])
            stats["progress"] += float(w.s[i] / w.cum[i, w.nseg[i]])
            stats["length"] += int(env.t[i])
        ep_reward[done] = 0.0
        started += restart_within_budget(env, done, active, episodes - started)
    k = max(stats["episodes"], 1)
    return {**{key: stats[key] / k for key in ("completed", "fell", "stopped", "reward", "progress", "length")},
            "episodes": stats["episodes"]}


def agent_policy(agent, generator: torch.Generator, greedy: bool):
    def policy(env: SketchVecEnv, feats: np.ndarray):
        obs = ObsBatch(torch.from_numpy(env.task.astype(np.int64)), torch.from_numpy(env.symbols().astype(np.int64)),
                       features=torch.from_numpy(feats))
        with torch.no_grad():
            return choose(agent, obs, generator, greedy)
    return policy


def random_policy(seed: int):
    gen = np.random.default_rng(seed)

    def policy(env: SketchVecEnv, feats: np.ndarray):
        return {"control": gen.uniform(-1, 1, (env.num_envs, 8)), "stop": np.zeros(env.num_envs, np.int64)}
    return policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", nargs="?", help="run folder (omit with --random)")
    parser.add_argument("--random", action="store_true", help="uniform random torques, never STOP")
    parser.add_argument("--tasks", nargs="+", default=[f"path {i}" for i in range(4)])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--num-envs", type=int, default=25)
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--greedy", action="store_true", help="Gaussian means, STOP when p > 1/2")
    parser.add_argument("--world-file", help="evaluate in this world file instead of the run's (same features and "
                                             "tasks; e.g. the run's world without a training-only start push)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.random:
        def make(task):
            return make_sketch_env("cliff", args.num_envs, tasks=[task])
        policy = random_policy(args.seed)
    else:
        from sketchrl.training.evaluate import load_run

        loaded = load_run(args.run)
        if args.world_file:
            loaded = dataclasses.replace(loaded, config=dataclasses.replace(loaded.config, world_file=args.world_file))

        def make(task):
            return loaded.make_env(args.num_envs, [task])
        policy = agent_policy(loaded.agent, torch.Generator().manual_seed(args.seed), args.greedy)
    rows = {}
    for t, task in enumerate(args.tasks):
        rows[task] = run_episodes(make(task), policy, args.episodes, args.seed + t)
        print(json.dumps({"task": task, **{k: round(v, 3) for k, v in rows[task].items()}}), flush=True)
    mean = {k: round(float(np.mean([r[k] for r in rows.values()])), 3) for k in ("completed", "fell", "stopped", "progress", "reward")}
    print(json.dumps({"mean": mean, "run": args.run or "random", "greedy": args.greedy}))


if __name__ == "__main__":
    main()
