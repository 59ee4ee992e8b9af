"""Cliff runs side by side at equal env steps: training completion and reward, a table and a PNG.

    .venv/bin/python benchmarks/cliff_compare.py RUN [RUN ...] [--marks 0.25 0.5 1 2] [--window 0.2] [--png out.png]
    .venv/bin/python benchmarks/cliff_compare.py RUN --by-length [--marks ...] [--png out.png]

For each mark (millions of env steps) and run: the mean over the rounds whose
cumulative env steps fall in ``(mark - window, mark]`` of the share of training
episodes completed (goal reached at the final STOP) and of the mean episode
reward, both averaged over the tasks the run trained on, and the training wall
time at the mark. A window in env steps (not a count of rounds) keeps runs
with different round sizes comparable. Runs that have not reached a mark leave
the cell empty. ``--by-length`` splits each cell by the length of the tasks'
sketches (one-, two-, three-segment paths), averaging over the tasks of that
length drawn in each round: how a staged run's longer paths catch up.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sketchrl.experiments.figures import Curve, Panel, plot_curves
from sketchrl.spec import load_world_spec
from sketchrl.training.runs import Run, load_run


def drawn_mean(table: dict | None) -> float:
    values = [v for v in (table or {}).values() if v is not None]
    return float(np.mean(values)) if values else float("nan")


def series(run: Run) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(env steps, completion, reward, wall seconds) per metrics row, over the drawn tasks."""
    rows = run.metrics
    return (run.transitions(), np.array([drawn_mean(r.get("task_completion")) for r in rows]),
            np.array([drawn_mean(r.get("task_reward")) for r in rows]),
            np.array([float(r.get("wall_seconds") or np.nan) for r in rows]))


def sketch_lengths(run: Run) -> dict[str, int]:
    """Task name -> sketch length, from the run's world file (the packaged one when it names none)."""
    spec = load_world_spec(run.config.get("world_file") or run.world, expected_name=run.world)
    return {task.name: len(task) for task in spec.tasks}


def completion_by_length(run: Run) -> dict[int, np.ndarray]:
    """Per sketch length, per metrics row: the training completion averaged over that length's drawn tasks."""
    lengths = sketch_lengths(run)
    out = {n: [] for n in sorted(set(lengths.values()))}
    for row in run.metrics:
        table = row.get("task_completion") or {}
        for n, values in out.items():
            drawn = [v for t, v in table.items() if v is not None and lengths.get(t) == n]
            values.append(float(np.mean(drawn)) if drawn else float("nan"))
    return {n: np.array(v) for n, v in out.items()}


def at_mark(steps: np.ndarray, values: np.ndarray, mark: float, window: float) -> float | None:
    inside = (steps > mark - window) & (steps <= mark)
    if steps.size == 0 or steps[-1] < mark or not inside.any():
        return None
    return float(np.nanmean(values[inside]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--marks", nargs="+", type=float, default=[0.25, 0.5, 0.75, 1.0, 1.5, 2.0])
    parser.add_argument("--window", type=float, default=0.2, help="millions of env steps averaged before each mark")
    parser.add_argument("--png", type=Path, default=None)
    parser.add_argument("--by-length", action="store_true",
                        help="one column per run and sketch length (the training completion of that length's tasks)")
    args = parser.parse_args()
    runs = [load_run(p) for p in args.runs]
    if args.by_length:
        print_by_length(runs, args)
        return
    data = {run.name: series(run) for run in runs}
    print("| env steps (M) | " + " | ".join(run.name for run in runs) + " |")
    print("|---|" + "---|" * len(runs))
    for mark in args.marks:
        cells = []
        for run in runs:
            steps, comp, rew, wall = data[run.name]
            m, w = mark * 1e6, args.window * 1e6
            c = at_mark(steps, comp, m, w)
            if c is None:
                cells.append("")
                continue
            t = wall[np.searchsorted(steps, m)] if np.any(steps >= m) else float("nan")
            cells.append(f"{c:.2f} (reward {at_mark(steps, rew, m, w):.2f}, {t:.0f} s)")
        print(f"| {mark:g} | " + " | ".join(cells) + " |")
    print("\ncells: training completion over the run's tasks (mean episode reward, training wall time at the mark)")
    print("reproduce: .venv/bin/python benchmarks/cliff_compare.py " + " ".join(map(str, args.runs))
          + " --marks " + " ".join(f"{m:g}" for m in args.marks) + f" --window {args.window:g}")
    if args.png:
        panels = [Panel([Curve(data[r.name][0] / 1e6, data[r.name][1], label=r.name) for r in runs],
                        xlabel="env steps (millions)", ylabel="training completion (drawn tasks)", ylim=(0, 1)),
                  Panel([Curve(data[r.name][3] / 60, data[r.name][1], label=r.name) for r in runs],
                        xlabel="training wall time (minutes)", ylabel="training completion (drawn tasks)", ylim=(0, 1))]
        print("wrote", plot_curves(panels, args.png, size=(11, 4.2)))


def smoothed_curve(name: str, steps: np.ndarray, values: np.ndarray, window: float) -> Curve:
    """The windowed mean of ``at_mark`` every half window (millions of env steps): a readable curve of noisy rounds."""
    grid = np.arange(window, steps[-1] / 1e6 + 1e-9, window / 2)
    means = [at_mark(steps, values, m * 1e6, window * 1e6) for m in grid]
    return Curve(grid, np.array([np.nan if m is None else m for m in means]), label=name)


def print_by_length(runs: list[Run], args: argparse.Namespace) -> None:
    columns = []
    for run in runs:
        steps = run.transitions()
        for n, values in completion_by_length(run).items():
            if np.isfinite(values).any():
                columns.append((f"{run.name}, length {n}", steps, values))
    print("| env steps (M) | " + " | ".join(name for name, _, _ in columns) + " |")
    print("|---|" + "---|" * len(columns))
    for mark in args.marks:
        cells = [at_mark(steps, values, mark * 1e6, args.window * 1e6) for _, steps, values in columns]
        print(f"| {mark:g} | " + " | ".join("" if c is None or np.isnan(c) else f"{c:.2f}" for c in cells) + " |")
    print("\ncells: training completion over the drawn tasks of that sketch length, mean of the rounds in the window")
    print("reproduce: .venv/bin/python benchmarks/cliff_compare.py " + " ".join(map(str, args.runs)) + " --by-length"
          + " --marks " + " ".join(f"{m:g}" for m in args.marks) + f" --window {args.window:g}"
          + (f" --png {args.png}" if args.png else ""))
    if args.png:
        curves = [smoothed_curve(name, steps, values, args.window) for name, steps, values in columns]
        panel = Panel(curves, xlabel="env steps (millions)",
                      ylabel=f"training completion (mean over {args.window:g}M steps)", ylim=(0, 1))
        print("wrote", plot_curves([panel], args.png, size=(7.5, 4.2)))


if __name__ == "__main__":
    main()
