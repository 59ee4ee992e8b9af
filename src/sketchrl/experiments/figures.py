"""Learning-curve figures drawn from run folders: the project's one curve plotter.

* :func:`plot_curves` - the plotter: one or more panels of curves (each with an
  optional dashed reference line in its colour) and an optional step curve on a
  right-hand axis; every figure below, and the benchmark scripts' figures, are
  drawn by it;
* :func:`plot_comparison` - mean reward vs episodes of several runs on one
  world, with the paper's value at 3M episodes as a dashed line per curve
  (Figure 4a craft, 4b maze; Figure 5a/b for the ablations);
* :func:`plot_learning_curve` - one run: mean reward, every task's reward and
  the curriculum's maximum sketch length;
* :func:`plot_seed_spread` - a box and strip per settings group: one point per
  run (seed) of its final value, so groups of seeds can be compared by spread.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; never open a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sketchrl.experiments.reference import PAPER_EPISODES  # noqa: E402
from sketchrl.training.runs import Run  # noqa: E402


@dataclass
class Curve:
    """One line of a panel; ``reference`` draws a dashed horizontal line in the line's colour."""

    x: Sequence[float] | np.ndarray
    y: Sequence[float] | np.ndarray
    label: str | None = None
    width: float = 1.6
    alpha: float = 1.0
    colour: str | None = None
    marker: str | None = None
    reference: float | None = None
    #: matplotlib line style ("-", ":", "--", ...)
    style: str = "-"


@dataclass
class Panel:
    """One set of axes: its curves, labels, limits, legend and an optional step curve on a right-hand axis."""

    curves: Sequence[Curve]
    title: str = ""
    xlabel: str = "episodes (millions)"
    ylabel: str = "mean reward over all tasks"
    ylim: tuple[float, float] | None = (-0.02, 1.02)
    xlim: tuple[float, float] | None = None
    grid: bool = True
    legend_loc: str = "best"
    legend_size: float = 8
    legend_columns: int = 1
    #: a step curve (``where="post"``) drawn on a second y axis, e.g. the curriculum's l_max
    steps: Curve | None = None
    steps_label: str = ""


def _draw(ax, panel: Panel) -> None:
    for c in panel.curves:
        (line,) = ax.plot(c.x, c.y, c.style, label=c.label, linewidth=c.width, alpha=c.alpha, color=c.colour,
                          marker=c.marker)
        if c.reference is not None:
            ax.axhline(c.reference, color=line.get_color(), linestyle="--", linewidth=0.9, alpha=0.8)
    if panel.xlim is not None:
        ax.set_xlim(*panel.xlim)
    if panel.ylim is not None:
        ax.set_ylim(*panel.ylim)
    ax.set_xlabel(panel.xlabel)
    ax.set_ylabel(panel.ylabel)
    ax.set_title(panel.title)
    if panel.grid:
        ax.grid(alpha=0.3)
    if panel.steps is not None:
        s = panel.steps
        ax2 = ax.twinx()
        ax2.step(s.x, s.y, where="post", color=s.colour or "grey", linestyle=":", linewidth=s.width)
        ax2.set_ylabel(panel.steps_label)
    if any(c.label for c in panel.curves):
        ax.legend(loc=panel.legend_loc, fontsize=panel.legend_size, ncol=panel.legend_columns)


def plot_curves(panels: Sequence[Panel], path: Path | str, size: tuple[float, float] = (6.4, 4.2)) -> Path:
    """Draw ``panels`` side by side into the PNG ``path`` (written atomically); returns ``path``."""
    fig, axes = plt.subplots(1, len(panels), figsize=size, squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        _draw(ax, panel)
    return _save(fig, Path(path))


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def _millions(x: np.ndarray) -> np.ndarray:
    return x / 1e6


def plot_comparison(
    runs: Sequence[Run],
    path: Path,
    title: str,
    name_of: Callable[[Run], str],
    reference_of: Callable[[Run], float | None] | None = None,
    overlay_of: Callable[[Run], tuple[np.ndarray, np.ndarray, str] | None] | None = None,
) -> Path:
    """Mean reward vs episodes, one curve per run, labelled ``name_of(run)``.

    ``reference_of(run)`` gives the paper's value at 3M episodes for that run,
    drawn as a dashed horizontal line in the curve's colour. ``overlay_of(run)``
    gives another curve ``(episodes, mean reward, label)`` for that run, drawn
    dotted in its colour (e.g. the authors' own run of the same agent,
    :mod:`sketchrl.experiments.authors_runs`); each is drawn once.
    """
    names = [name_of(r) for r in runs]
    repeated = {n for n in names if names.count(n) > 1}
    # partial runs would vanish on a 0-3M axis: the axis ends at the longest run
    right = min(max(float(r.episodes().max()) for r in runs), PAPER_EPISODES)
    curves = [Curve(_millions(run.episodes()), run.mean_rewards(),
                    label=f"{name} ({run.name})" if name in repeated else name,
                    reference=reference_of(run) if reference_of else None, colour=f"C{i % 10}")
              for i, (run, name) in enumerate(zip(runs, names, strict=True))]
    overlaid: set[str] = set()
    for i, run in enumerate(runs):
        extra = overlay_of(run) if overlay_of else None
        if extra is None or extra[2] in overlaid:
            continue
        overlaid.add(extra[2])
        curves.append(Curve(_millions(np.asarray(extra[0], float)), extra[1], label=extra[2], colour=f"C{i % 10}",
                            style=":", width=1.8))
        right = max(right, min(float(np.max(extra[0])), PAPER_EPISODES * 1.05))
    notes = [n for n, on in (("dashed: paper at 3M episodes", reference_of), ("dotted: the authors' run", overlaid))
             if on]
    panel = Panel(curves, title=title + (f"\n({'; '.join(notes)})" if notes else ""),
                  xlim=(0, right / 1e6 * 1.03 if right > 0 else 1))
    return plot_curves([panel], path, size=(6.4, 4.2))


def plot_completion(runs: Sequence[Run], path: Path, title: str, name_of: Callable[[Run], str],
                    reference_of: Callable[[Run], float | None] | None = None) -> Path:
    """Continuous worlds (Figure 4c): the share of episodes completed, averaged over every task (a
    task not drawn counts 0), against episodes (left) and env steps (right: equal steps)."""
    panels = []
    for heading, xlabel, x_of in ((title, "episodes (millions)", Run.episodes),
                                  ("the same at equal env steps", "env steps (millions)", Run.transitions)):
        curves = [Curve(_millions(x_of(run)), run.mean_completions(), label=name_of(run),
                        reference=reference_of(run) if reference_of else None, colour=f"C{i % 10}")
                  for i, run in enumerate(runs)]
        panels.append(Panel(curves, title=heading, xlabel=xlabel, ylabel="paths completed (mean over all tasks)"))
    return plot_curves(panels, path, size=(11.0, 4.2))


def learning_curve_panel(run: Run, reference: float | None = None) -> Panel:
    """One run: mean reward (bold; ``reference`` dashed), each task's reward (thin) and l_max (right axis)."""
    x = _millions(run.episodes())
    curves = [Curve(x, run.task_curve(task), label=task, width=0.8, alpha=0.7)
              for task in run.task_names() if not np.all(np.isnan(run.task_curve(task)))]
    curves.append(Curve(x, run.mean_rewards(), label="mean over all tasks (a task not drawn counts 0)", width=2.2, colour="black",
                        reference=reference))
    l_max = run.l_max()
    steps = None
    if any(v is not None for v in l_max):
        steps = Curve(x, [math.nan if v is None else v for v in l_max], width=1.2)
    variant = f", {run.variant}" if run.variant else ""
    return Panel(curves, title=f"{run.name}: {run.world} / {run.agent}{variant}, seed {run.seed}",
                 ylabel="reward", legend_loc="upper left", legend_size=7, legend_columns=2,
                 steps=steps, steps_label="curriculum l_max (dotted)")


def plot_learning_curve(run: Run, path: Path, reference: float | None = None) -> Path:
    """One run's :func:`learning_curve_panel` as a PNG."""
    return plot_curves([learning_curve_panel(run, reference)], path, size=(7.2, 4.4))


def plot_seed_spread(groups: Sequence[tuple[str, Sequence[float]]], path: Path | str, title: str,
                     ylabel: str = "final mean reward over all tasks") -> Path:
    """One box (quartiles, whiskers to the extremes) and strip of points per ``(label, values)`` group.

    The points are jittered sideways by a fixed pattern (no randomness), so the
    same runs always draw the same figure; a group's mean is a black bar.
    """
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(groups) + 1.5), 4.2))
    for k, (_, values) in enumerate(groups):
        v = np.asarray(values, np.float64)
        v = v[~np.isnan(v)]
        if v.size == 0:
            continue
        ax.boxplot([v], positions=[k], widths=0.5, whis=(0, 100), showfliers=False,
                   medianprops={"color": "grey"})
        offsets = (np.arange(v.size) - (v.size - 1) / 2) * min(0.08, 0.4 / max(v.size, 1))
        ax.scatter(k + offsets, v, s=28, zorder=3, alpha=0.85)
        ax.hlines(v.mean(), k - 0.3, k + 0.3, colors="black", linewidth=2, zorder=4)
    ax.set_xticks(range(len(groups)), [f"{label}\n(n={len(values)})" for label, values in groups], fontsize=8)
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="y")
    return _save(fig, Path(path))
