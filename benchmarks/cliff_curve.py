"""The learning curve of a cliff run: a markdown table and a PNG.

    .venv/bin/python benchmarks/cliff_curve.py runs/<run> [--evals runs/cliff_eval_curve.txt] [--png out.png]

Reads the run's ``metrics.jsonl`` (mean training-episode reward per round over
the tasks it trained on) and, optionally, the lines written by evaluating
snapshots of it with ``benchmarks/cliff_eval.py`` (``time transitions
wall_seconds round {json}``), and prints one table row per ``--every`` rounds.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def load_rows(run: Path) -> list[dict]:
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]


def trained_mean(row: dict) -> float:
    values = [v for v in row["task_reward"].values() if v is not None]
    return sum(values) / max(len(values), 1)


def load_evals(path: Path) -> list[tuple[int, float, dict]]:
    out = []
    for line in path.read_text().splitlines():
        parts = line.split(" ", 4)
        if len(parts) == 5 and parts[4].startswith("{"):
            out.append((int(parts[1]), float(parts[2]), json.loads(parts[4])["mean"]))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--evals", type=Path)
    parser.add_argument("--every", type=int, default=20)
    parser.add_argument("--png", type=Path)
    args = parser.parse_args()
    rows = load_rows(args.run)
    print("| round | env steps | wall (s) | episodes | mean train-episode reward |")
    print("|---|---|---|---|---|")
    for r in rows[:: args.every] + ([rows[-1]] if (len(rows) - 1) % args.every else []):
        print(f"| {r['round']} | {r['transitions']:,} | {r['wall_seconds']:.0f} | {r['episodes']:,} | {trained_mean(r):.3f} |")
    evals = load_evals(args.evals) if args.evals else []
    if evals:
        print("\n| env steps | wall (s) | paths completed | fell | progress | reward |")
        print("|---|---|---|---|---|---|")
        for steps, wall, m in evals:
            print(f"| {steps:,} | {wall:.0f} | {m['completed']:.2f} | {m['fell']:.2f} | {m['progress']:.2f} | {m['reward']:.2f} |")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2 if evals else 1, figsize=(10 if evals else 5, 3.5), squeeze=False)
        ax[0, 0].plot([r["transitions"] / 1e6 for r in rows], [trained_mean(r) for r in rows])
        ax[0, 0].set(xlabel="env steps (millions)", ylabel="mean training-episode reward", title=args.run.name)
        if evals:
            xs = [e[0] / 1e6 for e in evals]
            for key in ("completed", "fell", "progress"):
                ax[0, 1].plot(xs, [e[2][key] for e in evals], marker="o", label=key)
            ax[0, 1].set(xlabel="env steps (millions)", ylabel="share of episodes / of path", ylim=(0, 1))
            ax[0, 1].legend()
        fig.tight_layout()
        fig.savefig(args.png, dpi=100)
        print(f"\nwrote {args.png}")


if __name__ == "__main__":
    main()
