"""Probe trained option-critic runs: rewards, terminations and how episodes end.

For each run folder: the training reward per task of its last full round
(``metrics.jsonl``), then one sampler batch (``--transitions``, default 20000)
drawn with the run's final weights and exploration (its saved epsilon, the
curriculum's task weights), from which it reports

* ``beta``: the mean termination probability ``beta_w(s)`` of the option
  carried into each step (steps after an episode's first);
* ``steps/switch``: steps per change of option (a terminated option re-chosen greedily does not count);
* ``by terminate``: the share of episodes ended by the "terminate" choice, and
  ``unpaid``: the share ended by a terminate that paid nothing (goal not met);
* ``truncated``: the share that hit the episode cap.

    python benchmarks/oc_probe.py RUN [RUN ...] [--transitions 20000]

One markdown table row per run goes to stdout (docs/baselines-options.md,
benchmarks/RESULTS.md "Option-critic: termination remedies").
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from sketchrl.training.qlearning import episode_rows
from sketchrl.training.trainer import Trainer, load_run_config


def last_full_round(run: Path) -> dict:
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    sizes = np.diff([0] + [r["episodes"] for r in rows])
    full = [r for r, n in zip(rows, sizes, strict=True) if n >= 0.5 * np.median(sizes)]
    return full[-1]


def probe(run: Path, transitions: int) -> dict:
    cfg = load_run_config(run)
    trainer = Trainer(cfg, run, resume=True)
    agent, k = trainer.agent, trainer.agent.num_options
    trainer._start_round()
    batch = trainer.sampler.sample(agent, transitions)
    rec = batch.record.numpy()
    choice, prev = rec[:, 0], rec[:, 1]
    _, last, _ = episode_rows(batch.episode_length, batch.episode_reward)
    reward = batch.reward.numpy()
    carried = prev >= 0
    with torch.no_grad():
        beta = agent.termination(batch.obs).numpy()
    b = beta[np.arange(len(prev)), np.maximum(prev, 0)][carried]
    decisions = (~carried) | (choice != prev)
    ended_term = choice[last] == k
    unpaid = ended_term & (reward[last] <= 0)
    return {"beta": float(b.mean()) if b.size else float("nan"), "steps_per_switch": float(1 / decisions.mean()),
            "by_terminate": float(ended_term.mean()), "unpaid": float(unpaid.mean()),
            "truncated": float(1 - ended_term.mean()), "epsilon": float(agent.epsilon),
            "episodes": len(batch.episode_length)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--transitions", type=int, default=20000)
    args = parser.parse_args()
    print("| run | episodes | plank | stick | beta | steps/switch | by terminate | unpaid | truncated |")
    print("|---|---|---|---|---|---|---|---|---|")
    for run in map(Path, args.runs):
        row = last_full_round(run)
        p = probe(run, args.transitions)
        tr = row["task_reward"]
        print(f"| {run.name} | {row['episodes']} | {tr.get('make plank') or 0:.3f} | {tr.get('make stick') or 0:.3f} "
              f"| {p['beta']:.3f} | {p['steps_per_switch']:.2f} | {p['by_terminate']:.3f} | {p['unpaid']:.3f} "
              f"| {p['truncated']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
