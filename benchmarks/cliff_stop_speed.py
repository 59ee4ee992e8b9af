"""The torso's horizontal speed at a cliff run's completed final STOPs: what a skill hands to the next one.

    .venv/bin/python benchmarks/cliff_stop_speed.py runs/<run> [--tasks "path 0" ...] [--episodes 200] [--seed 7]

Samples actions as ``sketchrl eval`` does; prints the 10/25/50/75/90 % quantiles
of the speed (m/s) over the episodes that completed their path, and the share of
those at most 1 m/s (docs/cliff.md, "Handing over at rest").
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).parent))

from cliff_eval import agent_policy  # noqa: E402
from sketchrl.training.evaluate import load_run, restart_within_budget  # noqa: E402
from sketchrl.training.sampler import env_seeds  # noqa: E402


def stop_speeds(run: str, tasks: list[str], episodes: int, seed: int, num_envs: int = 32) -> np.ndarray:
    loaded = load_run(run)
    env = loaded.make_env(num_envs, tasks)
    policy = agent_policy(loaded.agent, torch.Generator().manual_seed(seed), False)
    env.reset(seed=env_seeds(seed, 0, num_envs))
    feats = np.zeros((num_envs, env.world.feature_size), np.float32)
    active = np.ones(num_envs, bool)
    started, speeds = num_envs, []
    while active.any():
        env.write_features(feats)
        res = env.step(policy(env, feats), active)
        done = active & (res.terminated | res.truncated)
        for i in np.flatnonzero(done & res.completed):
            speeds.append(float(np.hypot(*env.world.qvel[i, :2])))
        if done.any():
            started += restart_within_budget(env, done, active, episodes - started)
    return np.array(speeds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run")
    parser.add_argument("--tasks", nargs="+", default=["path 0", "path 1", "path 2", "path 3"])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    s = stop_speeds(args.run, args.tasks, args.episodes, args.seed)
    if not len(s):
        print(f"{args.run}: no completed episode in {args.episodes}")
        return
    q = np.quantile(s, [0.1, 0.25, 0.5, 0.75, 0.9])
    print(f"{args.run}: {len(s)} of {args.episodes} episodes completed; speed at the STOP (m/s), "
          f"10/25/50/75/90 %: {' / '.join(f'{v:.2f}' for v in q)}; at most 1 m/s: {np.mean(s <= 1.0):.2f}")
    print("reproduce: python benchmarks/cliff_stop_speed.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
