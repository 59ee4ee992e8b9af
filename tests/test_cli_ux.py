"""What a new user sees (issue 14, items 1-7): log lines, help, errors, evals that are kept, the report."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from sketchrl.cli import main
from sketchrl.commands._common import clean, suggest
from sketchrl.experiments import figures
from sketchrl.experiments.report import build_report
from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from sketchrl.training.trainer import Trainer, progress_line, resolve_progress
from training_toy import register


# --- item 1: progress ---------------------------------------------------------------------------
class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_auto_is_a_bar_on_a_terminal_and_lines_otherwise():
    assert resolve_progress("auto", _Tty()) == "bar"
    assert resolve_progress("auto", io.StringIO()) == "lines"
    assert resolve_progress(True) == "bar" and resolve_progress(False) == "off"
    assert TrainConfig(progress="false").validate().progress == "off"
    with pytest.raises(ValueError, match="--progress must be one of auto, bar, lines, off"):
        TrainConfig(progress="sometimes").validate()


def test_progress_line_has_the_round_counters_reward_speed_and_time_left():
    row = {"round": 3, "episodes": 150_000, "l_max": 2, "mean_reward": 0.4567, "episodes_per_second": 1000.0,
           "wall_seconds": 150.0}
    assert progress_line(row, 700_000) == ("round 3: 150,000/700,000 episodes (21%), l_max 2, mean reward 0.457, "
                                           "1,000 episodes/s, elapsed 2m30s, left ~9m10s")


def test_training_into_a_log_prints_one_plain_line_per_round(monkeypatch, tmp_path, capsys):
    world_file = register(monkeypatch, tmp_path)
    cfg = TrainConfig(world="corridor", world_file=str(world_file), episodes=300, num_envs=16,
                      batch_transitions=200, updates_per_round=5, hidden=16, tensorboard=False, seed=3)
    t = Trainer(cfg, tmp_path / "run")  # progress "auto"; pytest's stdout is not a terminal
    rows = t.train()
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("round ")]
    assert len(lines) == len(rows) >= 2 and "\r" not in out
    assert (tmp_path / "run" / runs.LOG).read_text().splitlines() == lines  # the run folder keeps the same log
    assert all(len(line) < 300 for line in out.splitlines())


# --- items 5 and 6: help, version, errors ----------------------------------------------------------
def test_top_level_help_and_version(capsys):
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    assert ":mod:" not in text and "``" not in text and "examples:" in text
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.startswith("sketchrl 0.")


def test_train_help_is_grouped_with_examples_and_each_default_once(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = capsys.readouterr().out
    for title in ("world:", "agent and model:", "optimiser:", "curriculum:", "budget and seed:", "output:",
                  "examples:"):
        assert f"\n{title}" in text
    assert "(default: None)" not in text
    flat = " ".join(text.split())
    assert "(default: all tasks of the world) (default" not in flat


@pytest.mark.parametrize("argv, line", [
    (["train", "--bogus"], "sketchrl train: error: unrecognized arguments: --bogus (see 'sketchrl train --help')"),
    (["eval", "run", "--episodes", "x"],
     "sketchrl eval: error: argument --episodes: expected an integer, got 'x' (see 'sketchrl eval --help')"),
    (["demo", "--delay", "nan"],
     "sketchrl demo: error: argument --delay: expected a finite number, got 'nan' (see 'sketchrl demo --help')"),
    (["render", "r", "--task", "t", "--out", "x.gif", "--fps", "0"],
     "sketchrl render: error: argument --fps: expected a number > 0, got '0' (see 'sketchrl render --help')"),
])
def test_a_bad_flag_is_one_line_with_the_command_prefix(argv, line, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [line]


@pytest.mark.parametrize("argv", [["train", "--tasks", "make plnk"], ["demo", "--tasks", "make plnk"],
                                  ["play", "craft", "--task", "make plnk"]])
def test_unknown_tasks_suggest_the_closest_and_show_no_package_paths(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"sketchrl {argv[0]}: error: unknown task 'make plnk'")
    assert "did you mean 'make plank'?" in err[0]
    assert str(Path(runs.__file__).resolve().parent.parent) not in err[0]


def test_messages_show_package_files_relative_and_commands_are_suggested(capsys):
    package = Path(runs.__file__).resolve().parent.parent
    assert clean(f"bad file {package / 'worlds' / 'craft' / 'craft.toml'}") == "bad file sketchrl/worlds/craft/craft.toml"
    assert suggest("trian", ["train", "eval"]) == "; did you mean 'train'?"
    with pytest.raises(SystemExit):
        main(["trian"])
    assert "did you mean 'train'?" in capsys.readouterr().err


def test_argument_errors_do_not_import_torch():
    code = ("import sys\nfrom sketchrl.cli import main\n"
            "try:\n    main(['train', '--bogus'])\nexcept SystemExit:\n    pass\n"
            "print('torch' in sys.modules, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


# --- items 2-4: evaluations kept, the report ------------------------------------------------------
def test_eval_keys_and_files_never_clobber_each_other(tmp_path):
    all_tasks = ["a", "b", "c"]
    assert runs.eval_key(None, 200, 12345) == "all__ep200__seed12345"
    assert runs.eval_key(["a", "b", "c"], 200, 1, all_tasks=all_tasks) == "all__ep200__seed1"
    assert runs.eval_key(["make bed", "a"], 50, 1, greedy=True) == "make_bed+a__ep50__seed1__greedy"
    full = {"tasks": {t: {"success": 1.0, "reward": 1.0, "episodes": 5} for t in all_tasks},
            "covers_all_tasks": True, "mean_reward": 1.0}
    part = {"tasks": {"a": {"success": 0.0, "reward": 0.0, "episodes": 5}}, "covers_all_tasks": False,
            "mean_reward": 0.0}
    assert runs.write_eval(tmp_path, full, key="all__ep5__seed1") == [
        tmp_path / "eval" / "all__ep5__seed1.json", tmp_path / runs.EVAL]
    assert runs.write_eval(tmp_path, part, key="a__ep5__seed1") == [tmp_path / "eval" / "a__ep5__seed1.json"]
    assert json.loads((tmp_path / runs.EVAL).read_text())["mean_reward"] == 1.0
    assert set(runs.read_keyed_evals(tmp_path)) == {"all__ep5__seed1", "a__ep5__seed1"}
    assert runs.write_eval(tmp_path, part, out=tmp_path / "x" / "mine.json") == [tmp_path / "x" / "mine.json"]


def _run(root: Path, name: str, seed: int, rewards: list[float], updates: list[int], episodes: list[int],
         evaluation: dict | None = None, keyed: dict | None = None, **config) -> Path:
    path = root / name
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"world": "craft", "agent": "modular", "seed": seed,
                                                   "episodes": episodes[-1], "updates_per_round": 500, **config}))
    rows = [{"round": k + 1, "updates": u, "episodes": e, "wall_seconds": 10.0 * (k + 1), "l_max": 2,
             "mean_reward": r, "task_reward": {"make plank": r, "make bed": None}}
            for k, (r, u, e) in enumerate(zip(rewards, updates, episodes, strict=True))]
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    if evaluation:
        (path / "eval.json").write_text(json.dumps(evaluation))
    for key, result in (keyed or {}).items():
        (path / "eval").mkdir(exist_ok=True)
        (path / "eval" / f"{key}.json").write_text(json.dumps(result))
    return path


def test_report_uses_the_last_full_round_says_budgets_coverage_spread_and_titles_one_run_plots(
        tmp_path, monkeypatch):
    titles = []
    real = figures.plot_comparison
    monkeypatch.setattr(figures, "plot_comparison", lambda runs_, path, title, **kw: (
        titles.append(title), real(runs_, path, title, **kw))[1])
    bed = {"tasks": {"make bed": {"success": 0.69, "reward": 0.69, "episodes": 200}}, "covers_all_tasks": False,
           "world_tasks": 10}
    a = _run(tmp_path, "a", 0, [0.5, 0.8, 0.1], [500, 1000, 1005], [50_000, 100_000, 100_635],
             evaluation={"tasks": {"make plank": {"success": 0.9, "reward": 0.9, "episodes": 200}},
                         "mean_reward": 0.9, "covers_all_tasks": False, "world_tasks": 10},
             keyed={"make_bed__ep200__seed12345": bed}, tasks=["make plank"])
    loaded = runs.load_runs([a])
    assert loaded[0].final_mean_reward == 0.8 and loaded[0].final_round == 2
    report = build_report(loaded, tmp_path / "report")
    md = report.markdown
    assert "| 2 of 3 | 1 of 10 tasks | 0m30s | 101k episodes vs the paper's 3M |" in md
    assert "| make bed | 0.690 (unseen) |" in md
    assert titles and "agents compared" not in titles[0] and "Modular agent (a)" in titles[0]
    b = _run(tmp_path, "b", 1, [0.4, 0.6], [500, 1000], [50_000, 100_000], tasks=["make plank"])
    md2 = build_report(runs.load_runs([a, b]), tmp_path / "report2").markdown
    assert "Spread over seeds" in md2 and "| 2 | 0, 1 |" in md2 and "| 0.700 | 0.141 | 0.600 | 0.800 |" in md2  # mean, sd, min, max
    assert "agents compared" in titles[-1]


def test_budget_table_compares_full_runs_at_their_common_budget_and_partial_runs_at_their_own(tmp_path):
    from sketchrl.experiments import tables

    full = _run(tmp_path, "full", 0, [0.2, 0.5, 0.9], [500, 1000, 1500], [1_000_000, 2_000_000, 3_000_000])
    near = _run(tmp_path, "near", 0, [0.1, 0.4, 0.7], [500, 1000, 1500], [1_000_000, 2_000_000, 2_900_000],
                agent="joint")
    short = _run(tmp_path, "short", 0, [0.05], [500], [900_000], agent="option-critic")
    table = tables.budget_table(runs.load_runs([full, near, short]))
    assert "mean reward at 2,900,000 episodes" in table  # the short run does not drag it to 0.9M
    assert "| full | Modular | paper | 3,000,000 | 0.500 | 0.900 |" in table  # reward_at: the last row <= 2.9M
    assert "| short | Option-critic | paper | 900,000 | – (partial) | 0.050 |" in table


# --- item 7: demo ------------------------------------------------------------------------------------
def test_demo_in_a_log_says_to_use_gif_and_its_gifs_have_legend_and_caption(tmp_path, capsys):
    from PIL import Image

    assert main(["demo", "--tasks", "make plank", "--gif", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "--gif DIR writes every step" in out and "\x1b[2J" not in out
    with Image.open(tmp_path / "make_plank.gif") as gif:
        assert gif.size[0] == 320 and gif.size[1] > 320 + 34  # 32 px tiles, legend rows, caption


def test_demo_animates_on_a_terminal():
    from sketchrl.commands import demo

    out = _Tty()
    args = demo.argparse.Namespace(world="craft", tasks=["make plank"], seed=0, gif=None, delay=0.001)
    assert demo.run(args, stdout=out) == 0
    text = out.getvalue()
    assert text.count("\x1b[2J") > 3 and "SOLVED" in text
