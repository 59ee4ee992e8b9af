"""Markdown tables of runs beside the paper's numbers (docs/paper.md section 8)."""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path

from sketchrl.experiments import reference
from sketchrl.training import runs as run_files
from sketchrl.training.config import SETTINGS_PRESETS
from sketchrl.training.runs import DEFAULTS, Run

#: the adaptation folder inside a run (``sketchrl adapt``'s default ``--out``)
ADAPT_DIR = "adapt"


def fmt(value: float | None, digits: int = 3) -> str:
    """A number for a table; missing or NaN shows as an en dash."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}"


def fmt_gap(value: float | None, ref: float | None) -> str:
    if value is None or ref is None or math.isnan(value):
        return "–"
    return f"{value - ref:+.3f}"


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def run_reference(run: Run) -> float | None:
    """The paper's mean reward for the run's world, agent and variant (None if it has none)."""
    return reference.reference_mean(run.world, run.agent, run.critic, run.curriculum)


def short_count(n: float) -> str:
    """700000 -> "700k", 3000000 -> "3M", 1250000 -> "1.25M"."""
    if n >= 1e6:
        return f"{n / 1e6:.3g}M"
    if n >= 1e3:
        return f"{n / 1e3:.3g}k"
    return f"{int(n)}"


def budget_note(run: Run) -> str:
    """"" when the run trained the paper's 3M episodes, else e.g. "700k episodes vs the paper's 3M"."""
    if run.final_episodes >= reference.PAPER_EPISODES:
        return ""
    return f"{short_count(run.final_episodes)} episodes vs the paper's {short_count(reference.PAPER_EPISODES)}"


def fmt_seconds(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"


def summary_table(runs: Sequence[Run]) -> str:
    """One row per run: final mean reward (training and eval) beside the paper's number.

    The training reward is the last full round's (a short last round is skipped;
    the "round" column says which); "eval covers" says which tasks the eval mean
    is over; "budget" says when the run trained fewer episodes than the paper's 3M.
    """
    header = ["run", "world", "agent", "variant", "seed", "episodes", "mean reward (last full round)",
              "eval mean", "paper @3M", "gap", "round", "eval covers", "wall time", "budget"]
    rows = []
    for run in runs:
        ref = run_reference(run)
        target = run.target_episodes
        progress = f"{run.final_episodes:,}" + (f" / {target:,}" if target else "")
        rows.append([
            run.name, run.world, agent_label(run), run.variant or "paper", str(run.seed),
            progress, fmt(run.final_mean_reward), fmt(run.eval_mean_reward()), fmt(ref, 2),
            fmt_gap(run.final_mean_reward, ref), f"{run.final_round} of {len(run.metrics)}",
            run.eval_coverage() or "–", fmt_seconds(run.wall_seconds),
            (budget_note(run) or "3M, as the paper") if ref is not None else "–",
        ])
    return _markdown(header, rows)


def eval_task_table(runs: Sequence[Run]) -> str | None:
    """Per-task evaluation reward, one column per run with an evaluation (``eval.json`` and ``eval/*.json``).

    Tasks a run did not train on (``--tasks``) are marked "(unseen)". None when no run has an evaluation.
    """
    with_eval = [(r, r.all_eval_task_rewards()) for r in runs]
    with_eval = [(r, t) for r, t in with_eval if t]
    if not with_eval:
        return None
    tasks: list[str] = []
    for run, table in with_eval:
        for name in [*run.task_names(), *table]:
            if name not in tasks:
                tasks.append(name)
    rows = []
    for task in tasks:
        cells = [task]
        for run, table in with_eval:
            trained = run.config.get("tasks")
            unseen = trained is not None and task not in trained and task in table
            cells.append(fmt(table.get(task)) + (" (unseen)" if unseen else ""))
        rows.append(cells)
    return _markdown(["task", *[r.name for r, _ in with_eval]], rows)


def completion_table(runs: Sequence[Run]) -> str:
    """Cliff runs: share of paths completed (``eval.json``'s mean success) beside the paper's (Figure 4c)."""
    rows = []
    for run in runs:
        ref = reference.CLIFF_COMPLETION.get(run.agent)
        measured = run.eval_mean_success()
        rows.append([run.name, agent_label(run), run.variant or "paper", f"{run.final_episodes:,}",
                     fmt(measured), fmt(ref, 2), fmt_gap(measured, ref)])
    return _markdown(["run", "agent", "variant", "episodes", "paths completed (eval)", "paper", "gap"], rows)


def task_table(runs: Sequence[Run]) -> str:
    """Final per-task training reward, one column per run (and the paper's modular craft column)."""
    tasks: list[str] = []
    for run in runs:
        for name in run.task_names():
            if name not in tasks:
                tasks.append(name)
    with_paper = all(r.world == "craft" for r in runs)
    header = ["task", *[r.name for r in runs]] + (["paper modular"] if with_paper else [])
    finals = [r.final_task_rewards() for r in runs]
    rows = []
    for task in tasks:
        row = [task, *[fmt(f.get(task)) for f in finals]]
        if with_paper:
            row.append(fmt(reference.CRAFT_MODULAR_PER_TASK.get(task), 2))
        rows.append(row)
    means = ["**mean**", *[fmt(r.final_mean_reward) for r in runs]]
    if with_paper:
        means.append(fmt(reference.MEAN_REWARD["craft"]["modular"], 2))
    rows.append(means)
    return _markdown(header, rows)


def common_budget(runs: Sequence[Run]) -> int:
    """The episode count every run has reached (the smallest final count)."""
    return min(r.final_episodes for r in runs)


#: a run that trained fewer than this share of the longest run's episodes is *partial* in
#: :func:`budget_table`: it is shown at its own budget and does not set the common one
FULL_BUDGET_SHARE = 0.95


def budget_table(runs: Sequence[Run]) -> str:
    """Each run's mean reward at the episode count every full-budget run reached, and at its own last round.

    A run cut far short (below :data:`FULL_BUDGET_SHARE` of the longest) would pull
    the common count down to its own and hide the longer runs' later rounds, so it
    is left out of the common column and compared at its own budget.
    """
    longest = max(r.final_episodes for r in runs)
    full = [r for r in runs if r.final_episodes >= FULL_BUDGET_SHARE * longest]
    common = common_budget(full)
    rows = [[run.name, agent_label(run), run.variant or "paper", f"{run.final_episodes:,}",
             fmt(run.reward_at(common)) if run in full else "– (partial)", fmt(run.final_mean_reward)]
            for run in runs]
    return _markdown(["run", "agent", "variant", "episodes", f"mean reward at {common:,} episodes",
                      "at its last full round"], rows)


def ablation_table(runs: Sequence[Run], field: str) -> str:
    """Craft modular runs differing in ``field`` ('critic' or 'curriculum'), in the paper's order."""
    paper = reference.CRITIC_ABLATION if field == "critic" else reference.CURRICULUM_ABLATION
    order = {name: i for i, name in enumerate(paper)}
    ordered = sorted(runs, key=lambda r: order.get(getattr(r, field), len(order)))
    common = common_budget(runs)
    rows = []
    for run in ordered:
        value = getattr(run, field)
        ref = paper.get(value)
        rows.append([reference.label(value), run.name, f"{run.final_episodes:,}",
                     fmt(run.final_mean_reward), fmt(run.reward_at(common)), fmt(ref, 2),
                     fmt_gap(run.final_mean_reward, ref)])
    return _markdown([field, "run", "episodes", "mean reward (last full round)", f"at {common:,} episodes",
                      "paper @3M", "gap"], rows)


def _sd(values: Sequence[float]) -> float:
    """Sample standard deviation (NaN for fewer than two values)."""
    return statistics.stdev(values) if len(values) > 1 else math.nan


def seed_spread_table(groups: Mapping[str, Sequence[Run]], label: str = "settings",
                      figures: Mapping[str, str] | None = None) -> str:
    """Per group of runs (seeds of one setting): the final mean reward's mean, sd, min and max, beside the paper's.

    ``figures``: a paper figure per group name, shown as a column (``sketchrl reproduce``'s presets).
    """
    header = [label, *(["figure"] if figures is not None else []), "runs", "seeds", "episodes (M)", "mean", "sd",
              "min", "max", "eval mean", "paper @3M", "gap (mean)"]
    rows = []
    for name, members in groups.items():
        final = [r.final_mean_reward for r in members]
        evals = [e for e in (r.eval_mean_reward() for r in members) if e is not None]
        eps = sorted({round(r.final_episodes / 1e6, 2) for r in members})
        mean = sum(final) / len(final)
        ref = run_reference(members[0])
        rows.append([name, *([figures.get(name, "")] if figures is not None else []), str(len(members)),
                     ", ".join(str(r.seed) for r in members), ", ".join(f"{e:g}" for e in eps), fmt(mean),
                     fmt(_sd(final)), fmt(min(final)), fmt(max(final)),
                     fmt(sum(evals) / len(evals)) + f" (n={len(evals)})" if evals else "–", fmt(ref, 2),
                     fmt_gap(mean, ref)])
    return _markdown(header, rows)


#: settings that name a different algorithm of the same ``--agent`` rather than a variant of its settings:
#: (key, value) -> the suffix of the agent's label
AGENT_VARIANTS: Mapping[tuple[str, str], str] = {("oc_variant", "authors"): "as the authors ran it",
                                                  ("controller_replay", "per-task"): "per-task Q-learners"}


def agent_label(run: Run) -> str:
    """The agent's readable name, with its algorithm variant (``Option-critic, as the authors ran it``)."""
    suffix = [text for (key, value), text in AGENT_VARIANTS.items() if str(run.config.get(key)) == value]
    return ", ".join([reference.label(run.agent), *suffix])


def settings_label(run: Run, ignore: Sequence[str] = ()) -> str:
    """The run's agent and its settings apart from the seed (and the keys in ``ignore``): ``modular, paper``
    or ``modular, preset robust``.

    A preset's own values are folded into its name; settings given beside it are listed after it,
    and so is any of the preset's fields the run holds at another value (a run made before the
    preset gained that field, or with it overridden back to the default).
    """
    dev = {k: v for k, v in run.deviations().items() if k not in ignore}
    name = dev.pop("preset", None)
    parts = []
    if name is not None:
        own = SETTINGS_PRESETS.get(str(name), {})
        for key, value in own.items():
            held = run.config.get(key, DEFAULTS.get(key, value))
            if held == value:
                dev.pop(key, None)
            else:
                dev[key] = held
        # (Run.deviations drops the presets that set nothing but speed or the paper's values: paper, fast)
        parts.append(f"preset {name}")
    parts += [f"{k}={v}" for k, v in dev.items()]
    return f"{reference.label(run.agent)}, {' '.join(parts) or 'paper'}"


# --- Table 1: multitask / zero-shot / adaptation ------------------------------------
def zeroshot_reward(run: Run) -> float | None:
    """Mean reward over the held-out tasks in the run's ``zeroshot.json`` (None without one)."""
    path = run.path / run_files.ZEROSHOT
    if not path.is_file():
        return None
    result = run_files.read_zeroshot(path)
    if result.get("mean_reward") is not None:
        return float(result["mean_reward"])
    rewards = [e["reward"] for e in result.get("tasks", {}).values() if e.get("reward") is not None]
    return float(sum(rewards) / len(rewards)) if rewards else None


def adapted_tasks(folder: Path) -> list[str] | None:
    """The tasks an adaptation folder learns: ``adapt.json``'s (controller) or ``config.json``'s (from scratch)."""
    for name in ("adapt.json", run_files.CONFIG):
        path = folder / name
        if path.is_file():
            tasks = run_files.read_json_file(path).get("tasks")
            return list(tasks) if tasks else None
    return None


def adaptation_reward(run: Run) -> float | None:
    """Mean reward over the adapted tasks in the last full round of ``RUN/adapt`` (None without one; a last
    round the budget cut short holds a handful of episodes)."""
    folder = run.path / ADAPT_DIR
    path = folder / run_files.METRICS
    if not path.is_file():
        return None
    rows = run_files.read_metrics(path, strict=False)
    if not rows:
        return None
    last = rows[run_files.last_full_round(rows)]
    table = last.get("task_reward") or {}
    tasks = adapted_tasks(folder) or run.config.get("hold_out") or list(table)
    if not tasks:
        return float(last["mean_reward"])
    return float(sum(table.get(t) or 0.0 for t in tasks) / len(tasks))


def _mean(values: Sequence[float]) -> float | None:
    return float(sum(values) / len(values)) if values else None


def _deviates_exactly_by(run: Run, settings: Mapping[str, str]) -> bool:
    """True if the run's settings differ from the paper's by exactly ``settings`` (and ``--hold-out``)."""
    dev = {k: v for k, v in run.deviations().items() if k != "hold_out"}
    return set(dev) == set(settings) and all(str(dev[k]) == settings[k] for k in settings)


def _authors_settings(run: Run) -> bool:
    """True if the run deviates from the defaults exactly by its agent's authors' settings (and ``--hold-out``)."""
    from sketchrl.experiments.presets import AUTHORS_SETTINGS
    theirs = AUTHORS_SETTINGS.get(run.agent)
    return bool(theirs) and _deviates_exactly_by(run, theirs)


def _paper_settings(run: Run) -> bool:
    """True if the run deviates from the defaults only by its agent's paper curriculum (option-critic's
    weighting, ``reference.PAPER_CURRICULUM``) and ``--hold-out``."""
    curriculum = reference.PAPER_CURRICULUM.get(run.agent)
    return _deviates_exactly_by(run, {"curriculum": curriculum} if curriculum else {})


def table1_runs(runs: Sequence[Run], agent: str) -> tuple[list[Run], list[Run], str]:
    """``(multitask runs, held-out runs, settings)`` of ``agent`` for Table 1.

    A baseline run as the authors ran it (``experiments.presets.AUTHORS_SETTINGS``)
    is preferred where one exists (the baseline at its authors' strength, the
    one their numbers come from); otherwise runs with the paper's settings;
    held-out runs may add ``--hold-out``.
    """
    mine = [r for r in runs if r.world == "craft" and r.agent == agent]
    authors = [r for r in mine if _authors_settings(r)]
    paper = [r for r in mine if _paper_settings(r)]
    chosen, settings = (authors, "authors'") if authors else (paper, "paper")
    return (*_split_held_out(chosen), settings)


def _split_held_out(runs: Sequence[Run]) -> tuple[list[Run], list[Run]]:
    """``(runs trained on every task, runs trained with --hold-out)``."""
    return [r for r in runs if not r.config.get("hold_out")], [r for r in runs if r.config.get("hold_out")]


def _cli_name(key: str) -> str:
    """The ``--agent`` name of a key of the reference tables (``option_critic`` -> ``option-critic``)."""
    return {v: k for k, v in reference.AGENT_KEYS.items()}.get(key, key)


def table1_cells(runs: Sequence[Run]) -> dict[str, dict[str, tuple[float | None, int]]]:
    """agent -> column -> (our mean over runs, number of runs) for the craft runs given.

    multitask: the final mean reward of craft runs (nothing held out);
    zeroshot / adaptation: runs trained with ``--hold-out`` that have a
    ``zeroshot.json`` / an ``adapt`` folder; the runs per agent as
    :func:`table1_runs` picks them.
    """
    return {agent: _table1_cells(*table1_runs(runs, _cli_name(agent))[:2]) for agent in reference.TABLE1}


def _table1_cells(full_runs: Sequence[Run], held: Sequence[Run]) -> dict[str, tuple[float | None, int]]:
    full = [r.final_mean_reward for r in full_runs]
    zero = [v for v in (zeroshot_reward(r) for r in held) if v is not None]
    adapt = [v for v in (adaptation_reward(r) for r in held) if v is not None]
    return {"multitask": (_mean(full), len(full)), "zeroshot": (_mean(zero), len(zero)),
            "adaptation": (_mean(adapt), len(adapt))}


#: settings presets of the modular agent that get their own Table 1 row (beside the paper's settings)
TABLE1_PRESET_ROWS = ("robust",)
#: the modular agent's runs under the trainer's defaults (the corrected, overlapped update; --hold-out aside)
#: get a row of their own: label -> the settings they deviate from the paper's by
TABLE1_SETTINGS_ROWS: Mapping[str, Mapping[str, str]] = {
    "defaults (corrected update)": {"overlap": "True", "off_policy_correction": "truncated-is"},
}


def table1_settings_runs(runs: Sequence[Run], settings: Mapping[str, str]) -> tuple[list[Run], list[Run]]:
    """``(multitask runs, held-out runs)`` of the craft modular agent deviating from the paper's settings by
    exactly ``settings`` (and ``--hold-out``)."""
    return _split_held_out([r for r in runs if r.world == "craft" and r.agent == "modular"
                            and _deviates_exactly_by(r, settings)])


def table1_preset_runs(runs: Sequence[Run], preset: str) -> tuple[list[Run], list[Run]]:
    """``(multitask runs, held-out runs)`` of the craft modular agent under ``--preset preset`` alone."""
    return _split_held_out([r for r in runs if r.world == "craft" and r.agent == "modular"
                            and settings_label(r, ignore=("hold_out",)) == f"{reference.label('modular')}, preset {preset}"])


def table1(runs: Sequence[Run]) -> str:
    """Table 1 (craft): ours (seeds) beside the paper's, per agent and column."""
    cells = table1_cells(runs)
    names = {"multitask": "multitask", "zeroshot": "0-shot", "adaptation": "adaptation"}
    header = ["agent"]
    for col in reference.TABLE1_COLUMNS:
        header += [f"{names[col]} (ours)", f"{names[col]} (paper)"]
    rows = []
    for agent, paper in reference.TABLE1.items():
        settings = table1_runs(runs, _cli_name(agent))[2]
        rows.append(_table1_row(reference.label(agent) + (f", {settings} settings" if settings != "paper" else ""),
                                cells[agent], paper))
    modular_rows = [(f"preset {preset}", table1_preset_runs(runs, preset)) for preset in TABLE1_PRESET_ROWS]
    modular_rows += [(label, table1_settings_runs(runs, s)) for label, s in TABLE1_SETTINGS_ROWS.items()]
    for label, (full, held) in modular_rows:
        row_cells = _table1_cells(full, held)
        if any(n for _, n in row_cells.values()):
            rows.append(_table1_row(f"{reference.label('modular')}, {label}", row_cells, reference.TABLE1["modular"]))
    return _markdown(header, rows)


def _table1_row(label: str, cells: Mapping[str, tuple[float | None, int]],
                paper: Mapping[str, float | None]) -> list[str]:
    row = [label]
    for col in reference.TABLE1_COLUMNS:
        value, n = cells[col]
        row += [f"{fmt(value)} ({n} seed{'s' if n != 1 else ''})" if n else "–",
                "-" if paper[col] is None else fmt(paper[col], 2)]
    return row
