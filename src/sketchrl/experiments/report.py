"""The comparison report: figures and tables for a set of run folders.

:func:`build_report` groups runs by world and writes into one folder

* ``compare_<world>.png`` - every agent's mean reward vs episodes with the
  paper's agent-level methods (Figure 4a craft, 4b maze), only runs of the
  paper's critic and curriculum;
* ``ablation_critic.png`` / ``ablation_curriculum.png`` - craft modular runs
  that differ in critic (with the paper's curriculum) or in curriculum (with
  the paper's critic), when there are at least two (Figure 5a/b);
* ``seeds_<world>.png`` - when some settings group has runs on several
  seeds: a box and strip per group of runs that differ only in seed (world,
  agent and every non-neutral setting equal; a preset's name labels its group),
  with a table of n, mean, min and max;
* ``curve_<run>.png`` - each run's learning curve;
* ``completion_<world>.png`` - continuous worlds: the share of episodes
  completed per run, against episodes and against env steps (Figure 4c);
* ``report.md`` - the tables (for cliff runs also the share of paths
  completed, Figure 4c; for craft runs Table 1: multitask, zero-shot and
  adaptation, from ``zeroshot.json`` and ``RUN/adapt`` of ``--hold-out`` runs)
  beside docs/paper.md section 8's reference numbers.

Where the authors published their own run of an agent on a world
(:mod:`sketchrl.experiments.authors_runs`), the comparison figure overlays its
curve (dotted, the same metric: mean over the 10 tasks, undrawn = 0) and the
report adds a round-by-round table of each such run beside the authors' and
the gap between the final means.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sketchrl.experiments import authors_runs, figures, reference, tables
from sketchrl.experiments.tables import settings_label
from sketchrl.training.runs import Run

ABLATIONS = {
    "critic": "Critic ablation, craft (Figure 5a)",
    "curriculum": "Curriculum ablation, craft (Figure 5b)",
}


@dataclass
class Report:
    markdown: str
    figures: list[Path] = field(default_factory=list)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def comparison_groups(runs: Sequence[Run], world: str) -> dict[str, list[Run]]:
    """Runs of ``world`` to compare across agents, keyed by their shared variant ('' = the paper's settings).

    Variants that change the critic or the curriculum belong to the ablation figures instead.
    """
    groups: dict[str, list[Run]] = {}
    for run in runs:
        dev = run.deviations()
        if "curriculum" in dev and dev["curriculum"] == reference.PAPER_CURRICULUM.get(run.agent):
            dev.pop("curriculum")  # e.g. option-critic's weighting curriculum is its paper setting
        for key, value in tables.AGENT_VARIANTS:
            if str(dev.get(key)) == value:
                dev.pop(key)  # another algorithm of the agent, drawn beside the others under its own label
        if run.world == world and "critic" not in dev and "curriculum" not in dev:
            groups.setdefault(" ".join(f"{k}={v}" for k, v in dev.items()), []).append(run)
    return groups


def ablation_runs(runs: Sequence[Run], field_name: str) -> list[Run]:
    """Craft modular runs for one ablation figure: those varying only ``field_name`` from the paper's settings."""
    chosen = [r for r in runs if r.world == "craft" and r.agent == "modular"
              and set(r.deviations()) <= {field_name}]
    if len({getattr(r, field_name) for r in chosen}) < 2:
        return []
    return chosen


def seed_groups(runs: Sequence[Run], world: str) -> dict[str, list[Run]]:
    """Runs of ``world`` grouped by :func:`settings_label` (runs in a group differ only in seed or budget)."""
    groups: dict[str, list[Run]] = {}
    for run in runs:
        if run.world == world:
            groups.setdefault(settings_label(run), []).append(run)
    return groups


def authors_overlay(run: Run):
    """``(episodes, mean reward, label)`` of the authors' own run of this run's agent and world, or None."""
    theirs = authors_runs.authors_run(run.world, run.agent)
    if theirs is None:
        return None
    return theirs.episodes, theirs.mean_rewards(), f"{reference.label(run.agent)}, authors' run ({theirs.table})"


def authors_section(runs: Sequence[Run], rows: int = 15) -> list[str]:
    """Markdown: for each run with an authors' run of its agent, about ``rows`` rounds side by side and the final gap."""
    md: list[str] = []
    for run in runs:
        theirs = authors_runs.authors_run(run.world, run.agent)
        if theirs is None or not run.metrics:
            continue
        ours_final = float(run.mean_rewards()[-1])
        last = run.metrics[-1]
        every = max(1, -(-max(int(last["round"]), int(theirs.rounds[-1])) // rows))
        at = np.flatnonzero(theirs.rounds == int(last["round"]))
        same_round = f"{theirs.mean_rewards()[at[0]]:.3f}" if at.size else "-"
        md += [f"### {run.name} beside the authors' `{theirs.table}`", "", *textwrap.wrap(
               f"Last logged round {last['round']} ({last['episodes'] / 1e6:.2f}M episodes): mean {ours_final:.3f}; "
               f"the authors' at the same round {same_round}, at their end (round {int(theirs.rounds[-1])}, "
               f"{theirs.episodes[-1] / 1e6:.2f}M episodes) {theirs.final_mean:.3f}; gap to their final "
               f"{ours_final - theirs.final_mean:+.3f}. A round is 500 updates in both codes; causes of the "
               "differences: docs/baselines.md.", width=100), "",
               authors_runs.round_table(run.metrics, theirs, every=every), ""]
    return md


def build_report(runs: Sequence[Run], out: Path) -> Report:
    """Write every figure and ``report.md`` into ``out``; returns the markdown and figure paths."""
    out.mkdir(parents=True, exist_ok=True)
    report = Report(markdown="")
    md = ["# sketchrl report", "", *textwrap.wrap(
          "Mean training reward over all tasks in the run's last full round (a short last round, "
          "cut by the episode budget, is skipped; \"round\" says which was used; a task the curriculum "
          "has not reached counts 0), beside the paper's value at 3M episodes "
          "(Andreas et al. 2017; docs/paper.md section 8). Gap = measured − paper; \"budget\" says when "
          "a run trained fewer episodes than the paper, so the gap compares different budgets. "
          "\"eval covers\" names the tasks the eval mean is over.", width=100), "",
          "## All runs", "", tables.summary_table(runs), ""]

    worlds = list(dict.fromkeys(r.world for r in runs))
    for world in worlds:
        in_world = [r for r in runs if r.world == world]
        md += [f"## {world}", ""]
        for variant, compared in comparison_groups(runs, world).items():
            figure = {"craft": "Figure 4a", "maze": "Figure 4b"}.get(world, "")
            name = f"compare_{_safe(world)}" + (f"__{_safe(variant)}" if variant else "")
            if len(compared) > 1:
                title = f"{world}: agents compared" + (f" ({figure})" if figure else "")
            else:
                title = f"{world}: {reference.label(compared[0].agent)} agent ({compared[0].name})"
            path = figures.plot_comparison(
                compared, out / f"{name}.png", title + (f"\n{variant}" if variant else ""),
                name_of=tables.agent_label, reference_of=tables.run_reference,
                overlay_of=authors_overlay)
            report.figures.append(path)
            md += [f"![{world} comparison {variant}]({path.name})", ""]
            if len(compared) > 1:
                md += [tables.budget_table(compared), ""]
        if world == "cliff":
            path = figures.plot_completion(
                in_world, out / f"completion_{_safe(world)}.png",
                f"{world}: paths completed (Figure 4c; dashed: paper)",
                name_of=lambda r: f"{reference.label(r.agent)} ({r.name})",
                reference_of=lambda r: reference.CLIFF_COMPLETION.get(r.agent))
            report.figures.append(path)
            md += [f"![{world} paths completed]({path.name})", "",
                   "Paths completed (Figure 4c; `sketchrl eval` success, – without an eval.json):", "",
                   tables.completion_table(in_world), ""]
        md += ["Final per-task training reward (last full round):", "", tables.task_table(in_world), ""]
        md += authors_section([r for r in in_world if "critic" not in r.deviations()
                               and "curriculum" not in r.deviations()])
        groups = seed_groups(runs, world)
        if any(len(members) > 1 for members in groups.values()):
            path = figures.plot_seed_spread(
                [(label, [r.final_mean_reward for r in members]) for label, members in groups.items()],
                out / f"seeds_{_safe(world)}.png", f"{world}: spread over seeds (last full round)")
            report.figures.append(path)
            md += ["Spread over seeds: runs grouped by their settings apart from the seed (final mean "
                   "reward, last full round; partial runs count at the budget they reached):", "",
                   f"![{world} seed spread]({path.name})", "", tables.seed_spread_table(groups), ""]

    per_task_eval = tables.eval_task_table(runs)
    if per_task_eval:
        md += ["## Evaluation per task", "", *textwrap.wrap(
               "`sketchrl eval` reward per task (eval.json, then eval/*.json for tasks it lacks; "
               "\"(unseen)\": not among the run's training tasks):", width=100), "", per_task_eval, ""]

    if any(r.world == "craft" for r in runs):
        md += ["## Table 1: multitask, zero-shot and adaptation (craft)", "", *textwrap.wrap(
               "multitask: final mean reward over the 10 tasks of runs with the paper's settings; "
               "0-shot: `sketchrl zeroshot` mean reward on the held-out tasks of `--hold-out` runs "
               "(`zeroshot.json`); adaptation: mean reward on the held-out tasks in the last round of "
               "`sketchrl adapt` (`RUN/adapt`). Ours is the mean over runs (seeds); the paper's is one run "
               "(docs/paper.md section 8). A baseline's row takes its runs as the authors ran it where "
               "there are any; option-critic's paper setting is the weighting curriculum; the \"preset "
               "robust\" row is the modular agent under `--preset robust` with the paper's update, the "
               "\"defaults (corrected update)\" row under the trainer's defaults (overlapped, truncated-IS "
               "corrected; docs/experiments.md), beside the paper's numbers.",
               width=100), "",
               tables.table1(runs), ""]

    for field_name, title in ABLATIONS.items():
        chosen = ablation_runs(runs, field_name)
        if not chosen:
            continue
        paper = reference.CRITIC_ABLATION if field_name == "critic" else reference.CURRICULUM_ABLATION
        path = figures.plot_comparison(
            chosen, out / f"ablation_{field_name}.png", title,
            name_of=lambda r, f=field_name: reference.label(getattr(r, f)),
            reference_of=lambda r, f=field_name, p=paper: p.get(getattr(r, f)))
        report.figures.append(path)
        md += [f"## {title}", "", f"![{field_name} ablation]({path.name})", "",
               tables.ablation_table(chosen, field_name), ""]

    md += ["## Learning curves", ""]
    for run in runs:
        path = figures.plot_learning_curve(run, out / f"curve_{_safe(run.name)}.png")
        report.figures.append(path)
        md += [f"![{run.name}]({path.name})", ""]

    report.markdown = "\n".join(md)
    tmp = out / "report.md.tmp"
    tmp.write_text(report.markdown)
    tmp.replace(out / "report.md")
    return report
