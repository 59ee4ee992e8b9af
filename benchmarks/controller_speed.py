"""Speed of one per-task controller tick (``--controller-replay per-task``) against the dense step it replaces.

A tick is what the authors' per-task Q-learners do every 100 episodes: each of
the 10 craft tasks draws 2000 decisions from its own replay and takes one Q
step. Ours keeps the states sparse and writes the linear Q's gradient directly
(``PerTaskReplay.sample`` + ``q_step_per_task``); the reference is the dense
path on the same rows: each task's batch as dense float rows through the shared
controller's autograd step (``q_step``), as a dense per-task tick would run.
Both produce the same weights (tests/test_option_critic_authors.py).

    python benchmarks/controller_speed.py [--tasks 10] [--nonzero 30] [--repeats 5] [--threads 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from sketchrl.agents.controller import (
    LinearQ,
    PerTaskReplay,
    QSettings,
    q_step,
    q_step_per_task,
    sync_target,
)

FEATURES = 1076  # the craft world's features
CHOICES = 9  # 8 options + terminate


def filled_replay(tasks: int, nonzero: int, rng: np.random.Generator) -> PerTaskReplay:
    """Every task's replay full (50k + 5k decisions), states with ``nonzero`` ones among the craft features."""
    replay = PerTaskReplay(tasks, FEATURES, QSettings())
    n = 5000
    for task in range(tasks):
        for chunk in range(11):
            rows = np.zeros((n, FEATURES), np.float32)
            cols = np.argsort(rng.random((n, FEATURES)), axis=1)[:, :nonzero]
            np.put_along_axis(rows, cols, 1.0, axis=1)
            replay.push_episode({"task": np.full(n, task), "features": rows, "choice": rng.integers(0, CHOICES, n),
                                 "reward": (rng.random(n) < 0.1).astype(np.float32),
                                 "next_features": np.roll(rows, 1, axis=0), "done": rng.random(n) < 0.2},
                                success=chunk == 0)
    return replay


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=10)
    parser.add_argument("--nonzero", type=int, default=30, help="nonzero features per state (craft: ~25-60)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    replay = filled_replay(args.tasks, args.nonzero, rng)
    tasks = list(range(args.tasks))

    def models() -> tuple[LinearQ, LinearQ, torch.optim.Optimizer]:
        q, target = LinearQ(args.tasks, FEATURES, CHOICES, init="unit-scaling"), LinearQ(args.tasks, FEATURES, CHOICES)
        sync_target(q, target)
        return q, target, torch.optim.RMSprop(q.parameters(), lr=0.001, alpha=0.9, eps=1e-5)

    q, target, opt = models()
    ours = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        batch = replay.sample(tasks, 2000, rng)
        q_step_per_task(q, target, opt, torch.tensor(tasks), batch, 0.8)
        ours.append(time.perf_counter() - start)

    def dense(states_index: torch.Tensor, states_value: torch.Tensor) -> torch.Tensor:
        return torch.zeros(states_index.shape[0], FEATURES).scatter_add_(1, states_index, states_value)

    q, target, opt = models()
    reference = []
    for _ in range(args.repeats):
        batch = replay.sample(tasks, 2000, rng)  # drawn outside the timing: the dense rows are the reference's input
        rows = [{"task": batch["task"][k], "features": dense(batch["index"][k], batch["value"][k]),
                 "choice": batch["choice"][k], "reward": batch["reward"][k],
                 "next_features": dense(batch["next_index"][k], batch["next_value"][k]), "done": batch["done"][k]}
                for k in range(args.tasks)]
        start = time.perf_counter()
        for task_rows in rows:
            q_step(q, target, opt, task_rows, 0.8)
        reference.append(time.perf_counter() - start)
    ours_s, ref_s = float(np.median(ours)), float(np.median(reference))
    print(f"per-task tick, {args.tasks} tasks x 2000 decisions, {args.nonzero} nonzero of {FEATURES} features, "
          f"{args.threads} thread(s), median of {args.repeats}:")
    print(f"  ours (sparse sample + direct gradient): {ours_s * 1e3:8.1f} ms")
    print(f"  dense autograd steps (sample excluded): {ref_s * 1e3:8.1f} ms   ratio {ref_s / ours_s:.1f}x")
    print(f"  per 1M episodes (10,000 ticks): ours {ours_s * 1e4 / 60:.1f} min, dense {ref_s * 1e4 / 60:.1f} min")
    print("reproduce: python benchmarks/controller_speed.py " + " ".join(
        f"--{k} {v}" for k, v in vars(args).items()))


if __name__ == "__main__":
    main()
