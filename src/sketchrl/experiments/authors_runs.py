"""The authors' own training runs, per round, to overlay on ours.

The tables in ``sketchrl/experiments/authors_runs/`` (see the README there for
their provenance) hold, per curriculum round of one of the authors' published
runs, the episodes sampled so far, l_max and each task's curriculum weight and
mean training reward. :func:`authors_run` reads the table for an agent on a
world (the pairs in :data:`AUTHORS_RUNS`), with the authors' task names turned
into ours, and computes the same headline metric our runs log: the mean over
all the world's tasks, a task not drawn yet counting 0.

A round is 500 updates in both codes, so rows compare round by round; the
episode counts differ where the samplers do (docs/baselines.md).
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

#: folder of the tables (package data)
DATA = Path(__file__).with_name("authors_runs")

#: (world, agent) -> the authors' run table that ran that agent
AUTHORS_RUNS: dict[tuple[str, str], str] = {
    ("craft", "modular"): "craft_modular_state-baseline",
    ("craft", "joint"): "craft_joint-feat-plan",
    ("craft", "independent"): "craft_indep",
    ("maze", "modular"): "light_modular",
    ("maze", "joint"): "light_joint-feat-plan",
    ("maze", "independent"): "light_indep",
    # the paper's "Opt-Crit" curves (their figures notebook), runs of a model not in their published code
    ("craft", "option-critic"): "craft_unsup_unordered",
    ("maze", "option-critic"): "light_unsup_unordered",
}

#: tasks per world (the mean counts undrawn tasks as 0)
NUM_TASKS = {"craft": 10, "maze": 10}

_NAME = re.compile(r"^(\w+)\[(\w+)\]$")


@dataclass(frozen=True)
class AuthorsRun:
    """One of the authors' runs: arrays with one entry per round."""

    table: str
    world: str
    agent: str
    rounds: np.ndarray
    episodes: np.ndarray
    l_max: np.ndarray
    #: our task name -> reward per round (NaN before the task is drawn)
    task_reward: dict[str, np.ndarray]
    #: our task name -> curriculum weight per round (NaN before the task is drawn)
    task_weight: dict[str, np.ndarray]
    num_tasks: int

    def mean_rewards(self) -> np.ndarray:
        """Mean over the world's tasks per round, an undrawn task counting 0 (our runs' ``mean_reward``)."""
        total = np.zeros(len(self.rounds))
        for r in self.task_reward.values():
            total += np.nan_to_num(r, nan=0.0)
        return total / self.num_tasks

    @property
    def final_mean(self) -> float:
        return float(self.mean_rewards()[-1])


def _maze_names() -> dict[str, str]:
    """``LD`` -> ``room 2``: our maze tasks keyed by their sketch's initials."""
    try:
        from sketchrl.spec import load_world_spec
        spec = load_world_spec("maze", expected_name="maze")
    except Exception:  # noqa: BLE001 - a missing world file only loses the renaming
        return {}
    return {"".join(s[0].upper() for s in t.sketch): t.name for t in spec.tasks}


def our_task_name(world: str, name: str) -> str:
    """The authors' task name in ours: ``make[plank]`` -> ``make plank``, ``go[LD]`` -> ``room 2``."""
    m = _NAME.match(name)
    if not m:
        return name
    verb, arg = m.groups()
    if world == "maze" and verb == "go":
        return _maze_names().get(arg, name)
    return f"{verb} {arg}"


def available(world: str, agent: str) -> bool:
    return (world, agent) in AUTHORS_RUNS and (DATA / f"{AUTHORS_RUNS[world, agent]}.csv").is_file()


@cache
def authors_run(world: str, agent: str) -> AuthorsRun | None:
    """The authors' run of ``agent`` on ``world``, or None when they published none."""
    if not available(world, agent):
        return None
    table = AUTHORS_RUNS[world, agent]
    path = DATA / f"{table}.csv"
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no rows")
    tasks = list(dict.fromkeys(k[: -len(":reward")] for r in rows for k in r if k and k.endswith(":reward")))

    def column(key: str) -> np.ndarray:
        return np.array([float(r[key]) if r.get(key) not in (None, "") else np.nan for r in rows])

    return AuthorsRun(
        table=table, world=world, agent=agent,
        rounds=column("round").astype(int), episodes=column("episodes"), l_max=column("l_max"),
        task_reward={our_task_name(world, t): column(f"{t}:reward") for t in tasks},
        task_weight={our_task_name(world, t): column(f"{t}:weight") for t in tasks},
        num_tasks=NUM_TASKS.get(world, len(tasks)),
    )


def round_table(ours_rounds: list[dict], theirs: AuthorsRun, every: int = 1, tasks: list[str] | None = None) -> str:
    """A markdown table: per round, our episodes, l_max and mean beside the authors' (and chosen tasks).

    ``ours_rounds`` are a run's metrics rows; rows are matched by round number.
    """
    ours = {int(r["round"]): r for r in ours_rounds}
    theirs_mean = theirs.mean_rewards()
    tasks = tasks or []
    head = ["round", "ours: episodes", "l_max", "mean", "authors: episodes", "l_max", "mean"]
    head += [f"{t} (ours / authors)" for t in tasks]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    last = max(max(ours, default=0), int(theirs.rounds.max()))
    for k in range(1, last + 1):
        if k % every and k != last:
            continue
        o = ours.get(k)
        idx = np.flatnonzero(theirs.rounds == k)
        cells = [str(k)]
        cells += ([f"{o['episodes'] / 1e6:.2f}M", str(o.get("l_max", "-")), f"{o['mean_reward']:.3f}"]
                  if o else ["-", "-", "-"])
        cells += ([f"{theirs.episodes[idx[0]] / 1e6:.2f}M", str(int(theirs.l_max[idx[0]])),
                   f"{theirs_mean[idx[0]]:.3f}"] if idx.size else ["-", "-", "-"])
        for t in tasks:
            a = (o or {}).get("task_reward", {}).get(t)
            b = theirs.task_reward.get(t, np.full(len(theirs.rounds), np.nan))[idx[0]] if idx.size else np.nan
            cells.append(f"{'-' if a is None else f'{a:.2f}'} / {'-' if np.isnan(b) else f'{b:.2f}'}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
