"""`sketchrl report` on synthetic run folders written here."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

from sketchrl import cli
from sketchrl.experiments.reference import reference_mean
from sketchrl.experiments.report import ablation_runs, build_report
from sketchrl.training.runs import RunFolderError, load_run, load_runs

CRAFT_TASKS = ["make plank", "make stick", "get gem"]
MAZE_TASKS = ["room 1", "room 2"]


def write_run(root: Path, name: str, world: str, agent: str, final: dict[str, float | None],
              rounds: int = 4, critic: str = "state+task", curriculum: str = "length+weight",
              evaluation: dict | None = None, **extra) -> Path:
    """A run folder whose task rewards rise linearly to ``final`` over ``rounds`` rows."""
    path = root / name
    path.mkdir(parents=True)
    config = {"world": world, "agent": agent, "seed": 0, "critic": critic,
              "curriculum": curriculum, "episodes": 3_000_000, "threads": 1, **extra}
    (path / "config.json").write_text(json.dumps(config))
    lines = []
    for k in range(1, rounds + 1):
        tasks = {t: (None if v is None else v * k / rounds) for t, v in final.items()}
        mean = sum(0.0 if v is None else v for v in tasks.values()) / len(tasks)
        lines.append(json.dumps({"round": k, "updates": 500 * k, "episodes": 10_000 * k,
                                 "transitions": 10**6 * k, "l_max": 1 + k, "task_reward": tasks,
                                 "mean_reward": mean}))
    (path / "metrics.jsonl").write_text("\n".join(lines) + "\n")
    if evaluation is not None:
        (path / "eval.json").write_text(json.dumps(evaluation))
    return path


def is_png(path: Path) -> bool:
    with Image.open(path) as im:
        im.verify()
        return im.format == "PNG" and im.size[0] > 100 and im.size[1] > 100


@pytest.fixture
def runs(tmp_path):
    root = tmp_path / "runs"
    paths = [
        write_run(root, "craft-modular", "craft", "modular", {"make plank": 0.9, "make stick": 0.8, "get gem": 0.4},
                  evaluation={"task_reward": {"make plank": 1.0, "make stick": 0.5, "get gem": 0.0}}),
        write_run(root, "craft-joint", "craft", "joint", {"make plank": 0.6, "make stick": 0.3, "get gem": None}),
        write_run(root, "craft-critic-none", "craft", "modular", {"make plank": 0.3, "make stick": 0.3, "get gem": 0.0},
                  critic="none"),
        write_run(root, "craft-curriculum-none", "craft", "modular",
                  {"make plank": 0.6, "make stick": 0.0, "get gem": 0.0}, curriculum="none"),
        write_run(root, "maze-modular", "maze", "modular", {"room 1": 0.8, "room 2": 0.6}),
        write_run(root, "maze-modular-ent0", "maze", "modular", {"room 1": 0.9, "room 2": 0.9}, entropy_coef=0.0),
    ]
    return paths


def test_report_writes_valid_figures_and_the_right_numbers(runs, tmp_path):
    out = tmp_path / "report"
    report = build_report(load_runs(runs), out)
    names = {p.name for p in report.figures}
    assert {"compare_craft.png", "compare_maze.png", "ablation_critic.png", "ablation_curriculum.png"} <= names
    assert {f"curve_{p.name}.png" for p in runs} <= names
    for p in report.figures:
        assert p.exists() and is_png(p)
    md = (out / "report.md").read_text()
    assert md == report.markdown
    lines = md.splitlines()
    row = next(line for line in lines if line.startswith("| craft-modular | craft"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    # final mean of craft-modular = (0.9 + 0.8 + 0.4) / 3 = 0.7; eval mean = 0.5; paper 0.89
    assert cells[5] == "40,000 / 3,000,000"
    assert cells[6] == "0.700" and cells[7] == "0.500" and cells[8] == "0.89" and cells[9] == "-0.190"
    joint = next(line for line in lines if line.startswith("| craft-joint | craft"))
    # the never-drawn task counts 0 in the mean: (0.6 + 0.3 + 0) / 3 = 0.3; paper joint 0.49
    assert "| 0.300 |" in joint and "| 0.49 |" in joint and "-0.190" in joint
    maze = next(line for line in lines if line.startswith("| maze-modular | maze"))
    assert "| 0.700 |" in maze and "| 0.79 |" in maze
    critic = next(line for line in lines if line.startswith("| none | craft-critic-none"))
    assert "| 0.200 | 0.200 | 0.41 | -0.210 |" in critic
    # a run cut at half the budget does not pull the comparison down to its own: it is shown at its own
    short = write_run(tmp_path / "more", "maze-joint", "maze", "joint", {"room 1": 0.4, "room 2": 0.4}, rounds=2)
    md2 = build_report(load_runs([runs[4], short]), tmp_path / "r2").markdown
    assert "| mean reward at 40,000 episodes |" in md2
    assert "| maze-modular | Modular | paper | 40,000 | 0.700 | 0.700 |" in md2
    assert "| maze-joint | Joint | paper | 20,000 | – (partial) | 0.400 |" in md2
    # per-task table: plank row shows each craft run's final value and the paper's 0.95
    plank = next(line for line in lines if line.startswith("| make plank |"))
    assert plank.split("|")[2].strip() == "0.900" and plank.rstrip(" |").endswith("0.95")
    # a run off the paper's settings says so, keeps the paper's number as its target, gets its own figure
    ent0 = next(line for line in lines if line.startswith("| maze-modular-ent0 |"))
    assert "| entropy_coef=0.0 |" in ent0 and "| 0.900 | – | 0.79 | +0.110 |" in ent0
    assert "compare_maze__entropy_coef_0.0.png" in names
    assert "| paper |" in maze
    gem = next(line for line in lines if line.startswith("| get gem |"))
    assert gem.split("|")[3].strip() == "–"  # joint never drew it


def test_ablation_groups_keep_the_other_setting_at_the_papers_value(runs):
    loaded = load_runs(runs)
    critic = {r.name for r in ablation_runs(loaded, "critic")}
    curriculum = {r.name for r in ablation_runs(loaded, "curriculum")}
    assert critic == {"craft-modular", "craft-critic-none"}
    assert curriculum == {"craft-modular", "craft-curriculum-none"}
    assert ablation_runs([r for r in loaded if r.name != "craft-critic-none"], "critic") == []


def test_reference_lookup_follows_the_variant():
    assert reference_mean("craft", "modular", "state+task", "length+weight") == 0.89
    assert reference_mean("craft", "modular", "task", "length+weight") == 0.72
    assert reference_mean("craft", "modular", "state+task", "weight") == 0.68
    assert reference_mean("craft", "modular", "none", "none") is None
    assert reference_mean("maze", "independent") == 0.31
    assert reference_mean("maze", "joint", "none") is None


def test_missing_folder_and_empty_metrics_give_clear_errors(tmp_path, capsys):
    with pytest.raises(RunFolderError, match="no such run folder"):
        load_run(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "config.json").write_text("{}")
    with pytest.raises(RunFolderError, match="no metrics.jsonl"):
        load_run(empty)
    (empty / "metrics.jsonl").write_text("")
    with pytest.raises(RunFolderError, match="no metrics rows"):
        load_run(empty)
    (empty / "metrics.jsonl").write_text('{"episodes": 1}\n')
    with pytest.raises(RunFolderError, match="missing key 'mean_reward'"):
        load_run(empty)
    assert cli.main(["report", str(tmp_path / "nope"), "--out", str(tmp_path / "r")]) == 2
    assert "nope: no such run folder" in capsys.readouterr().err


def test_partial_last_line_of_a_killed_run_is_skipped(tmp_path):
    path = write_run(tmp_path, "r", "maze", "joint", {"room 1": 0.5})
    with (path / "metrics.jsonl").open("a") as f:
        f.write('{"round": 5, "episo')
    assert len(load_run(path).metrics) == 4


def test_cli_prints_and_writes_report(runs, tmp_path, capsys):
    out = tmp_path / "cli"
    assert cli.main(["report", *map(str, runs[:2]), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| craft-joint | craft | Joint |" in printed
    assert (out / "report.md").read_text().strip() == printed.strip()
    assert is_png(out / "compare_craft.png")
    assert not (out / "ablation_critic.png").exists()


def test_cliff_runs_get_the_paths_completed_table(tmp_path):
    ev = {"tasks": {"path 0": {"success": 0.6, "reward": 0.6, "episodes": 5},
                    "path 1": {"success": 0.2, "reward": 0.2, "episodes": 5}}}
    modular = write_run(tmp_path, "cliff-modular", "cliff", "modular", {"path 0": 0.5, "path 1": 0.1}, evaluation=ev)
    joint = write_run(tmp_path, "cliff-joint", "cliff", "joint", {"path 0": 0.1, "path 1": 0.0})
    md = build_report(load_runs([modular, joint]), tmp_path / "r").markdown
    assert "| cliff-modular | Modular | paper | 40,000 | 0.400 | 0.95 | -0.550 |" in md
    assert "| cliff-joint | Joint | paper | 40,000 | – | 0.37 | – |" in md


def test_cliff_runs_get_the_completion_figure_and_the_mean_counts_undrawn_tasks_as_zero(tmp_path):
    path = write_run(tmp_path, "cliff-modular", "cliff", "modular", {"path 0": 0.5, "path 1": None})
    lines = [json.loads(line) for line in (path / "metrics.jsonl").read_text().splitlines()]
    for k, row in enumerate(lines, start=1):
        row["task_completion"] = {"path 0": 0.2 * k, "path 1": None}
    (path / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in lines) + "\n")
    run = load_runs([path])[0]
    assert run.mean_completions().tolist() == pytest.approx([0.1, 0.2, 0.3, 0.4])
    build_report([run], tmp_path / "r")
    assert is_png(tmp_path / "r" / "completion_cliff.png")
