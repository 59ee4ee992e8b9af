"""The comparison report: figures and tables for a set of run folders.

:func:`build_report` groups runs by world and writes into one folder

* ``compare_<world>.png`` - every agent's mean reward vs episodes with the
  paper's agent-level methods (Figure 4a craft, 4b maze), only runs of the
  paper's critic and curriculum;
* ``ablation_critic.png`` / ``ablation_curriculum.png`` - craft modular runs
  that differ in critic (with the paper's curriculum) or in curriculum (with
  the paper's critic), when there are at least two (Figure 5a/b);
* ``curve_<run>.png`` - each run's learning curve;
* ``report.md`` - the tables beside SPEC section 8's reference numbers.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sketchrl.experiments import figures, reference, tables
from sketchrl.experiments.runs import DEFAULT_CRITIC, DEFAULT_CURRICULUM, Run

ABLATIONS = {
    "critic": ("Critic ablation, craft (Figure 5a)", DEFAULT_CURRICULUM, "curriculum"),
    "curriculum": ("Curriculum ablation, craft (Figure 5b)", DEFAULT_CRITIC, "critic"),
}


@dataclass
class Report:
    markdown: str
    figures: list[Path] = field(default_factory=list)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _is_paper_method(run: Run) -> bool:
    return run.critic == DEFAULT_CRITIC and run.curriculum == DEFAULT_CURRICULUM


def ablation_runs(runs: Sequence[Run], field_name: str) -> list[Run]:
    """Craft modular runs for one ablation figure: those varying ``field_name``, the other at the paper's value."""
    _, other_default, other = ABLATIONS[field_name]
    chosen = [r for r in runs if r.world == "craft" and r.agent == "modular"
              and getattr(r, other) == other_default]
    if len({getattr(r, field_name) for r in chosen}) < 2:
        return []
    return chosen


def build_report(runs: Sequence[Run], out: Path) -> Report:
    """Write every figure and ``report.md`` into ``out``; returns the markdown and figure paths."""
    out.mkdir(parents=True, exist_ok=True)
    report = Report(markdown="")
    md = ["# sketchrl report", "",
          "Mean reward over all tasks in the run's last logged round (a task the curriculum "
          "has not reached counts 0), beside the paper's value at 3M episodes "
          "(Andreas et al. 2017; SPEC section 8). Gap = measured − paper.", "",
          "## All runs", "", tables.summary_table(runs), ""]

    worlds = list(dict.fromkeys(r.world for r in runs))
    for world in worlds:
        in_world = [r for r in runs if r.world == world]
        compared = [r for r in in_world if _is_paper_method(r)]
        md += [f"## {world}", ""]
        if compared:
            figure = {"craft": "Figure 4a", "maze": "Figure 4b"}.get(world, "")
            path = figures.plot_comparison(
                compared, out / f"compare_{_safe(world)}.png",
                f"{world}: agents compared" + (f" ({figure})" if figure else ""),
                name_of=lambda r: reference.label(r.agent), reference_of=tables.run_reference)
            report.figures.append(path)
            md += [f"![{world} comparison]({path.name})", ""]
        md += ["Final per-task reward (last logged round):", "", tables.task_table(in_world), ""]

    for field_name, (title, _, _) in ABLATIONS.items():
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
