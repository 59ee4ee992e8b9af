"""Plot a run's training curve (mean reward, per-task rewards, l_max) to a small PNG.

    python benchmarks/craft_curve.py runs/bench_craft_modular_seed0 benchmarks/craft_modular_curve.png
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sketchrl.training.runs import read_metrics  # noqa: E402


def main(run: str, out: str) -> None:
    rows = read_metrics(run)
    x = [r["episodes"] / 1e6 for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4), dpi=80)
    for name in rows[0]["task_reward"]:
        y = [r["task_reward"][name] if r["task_reward"][name] is not None else float("nan") for r in rows]
        ax.plot(x, y, lw=0.8, alpha=0.6, label=name)
    ax.plot(x, [r["mean_reward"] for r in rows], "k", lw=2.2, label="mean (undrawn = 0)")
    ax.axhline(0.89, color="k", ls=":", lw=1, label="paper 0.89")
    ax2 = ax.twinx()
    ax2.step(x, [r["l_max"] for r in rows], "r--", lw=1, where="post")
    ax2.set_ylabel("l_max", color="r")
    ax2.set_ylim(0, 6)
    ax.set_xlabel("episodes (millions)")
    ax.set_ylabel("training reward per round")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=6, ncol=2, loc="lower right")
    ax.set_title(f"{run.rstrip('/').split('/')[-1]}: modular agent, craft", fontsize=9)
    fig.tight_layout()
    fig.savefig(out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
