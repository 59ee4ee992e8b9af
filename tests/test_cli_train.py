"""``sketchrl train | eval | render`` end to end on small craft runs, and their errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

from sketchrl.cli import main
from sketchrl.training import runs
from training_toy import register

SMALL = ["--episodes", "150", "--num-envs", "16", "--batch-transitions", "150", "--updates-per-round", "3",
         "--hidden", "16", "--progress", "false", "--tensorboard", "false"]


@pytest.fixture(scope="module")
def craft_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    assert main(["train", "--world", "craft", "--agent", "modular", "--seed", "1", "--out", str(out), *SMALL]) == 0
    return out


def test_train_writes_the_run_folder(craft_run, capsys):
    assert {p.name for p in craft_run.iterdir()} >= {runs.CONFIG, runs.METRICS, runs.CHECKPOINT}
    config = json.loads((craft_run / runs.CONFIG).read_text())
    assert config["seed"] == 1 and config["num_envs"] == 16 and config["lr"] == 0.001
    rows = runs.read_metrics(craft_run)
    assert rows and rows[-1]["episodes"] >= 150 and len(rows[0]["task_reward"]) == 10


def test_eval_prints_a_table_and_writes_eval_json(craft_run, capsys):
    assert main(["eval", str(craft_run), "--tasks", "make plank", "get gem", "--episodes", "20"]) == 0
    out = capsys.readouterr().out
    assert "make plank" in out and "get gem" in out and "success" in out
    # a 2-task eval is kept under its key and does not replace the run's full eval.json
    assert not (craft_run / runs.EVAL).exists()
    result = json.loads((craft_run / runs.EVAL_DIR / "make_plank+get_gem__ep20__seed12345.json").read_text())
    assert set(result["tasks"]) == {"make plank", "get gem"} and result["covers_all_tasks"] is False
    assert result["tasks"]["get gem"]["episodes"] == 20
    assert 0.0 <= result["mean_success"] <= 1.0


def test_render_writes_a_captioned_gif(craft_run, tmp_path, capsys):
    gif = tmp_path / "plank.gif"
    assert main(["render", str(craft_run), "--task", "make plank", "--out", str(gif), "--greedy"]) == 0
    with Image.open(gif) as img:
        assert img.n_frames >= 3
        assert img.height > img.width  # the caption strip under the square grid


def test_resume_continues_a_finished_run_only_with_more_episodes(craft_run, capsys):
    before = runs.read_metrics(craft_run)
    assert main(["train", "--resume", str(craft_run), "--progress", "false"]) == 0
    assert "already trained" in capsys.readouterr().out
    assert main(["train", "--resume", str(craft_run), "--episodes", "300", "--progress", "false"]) == 0
    after = runs.read_metrics(craft_run)
    assert after[: len(before)] == before and after[-1]["episodes"] >= 300
    assert main(["train", "--resume", str(craft_run), "--hidden", "64"]) == 2
    assert "cannot change on --resume" in capsys.readouterr().err


def test_fork_continues_a_run_under_another_world_file(craft_run, tmp_path, capsys):
    import sketchrl.worlds.craft as craft_pkg

    capped = tmp_path / "capped.toml"
    text = (Path(craft_pkg.__file__).parent / "craft.toml").read_text()
    capped.write_text(text.replace('name = "craft"', 'name = "craft"\nmax_subtask_steps = 5', 1))
    source_rows = runs.read_metrics(craft_run)
    out = tmp_path / "fork"
    assert main(["train", "--fork", str(craft_run), "--world-file", str(capped), "--out", str(out),
                 "--episodes", str(source_rows[-1]["episodes"] + 100), "--progress", "false"]) == 0
    assert f"round {len(source_rows)} of {craft_run}" in capsys.readouterr().out
    rows = runs.read_metrics(out)
    assert rows[: len(source_rows)] == source_rows and len(rows) > len(source_rows)
    assert json.loads((out / runs.FORK).read_text())["round"] == len(source_rows)
    assert (out / runs.WORLD).read_text() == capped.read_text() and runs.read_metrics(craft_run) == source_rows
    assert main(["train", "--fork", str(craft_run), "--out", str(tmp_path / "other")]) == 2
    assert "--fork RUN needs --out (the new folder) and --world-file" in capsys.readouterr().err
    assert main(["train", "--fork", str(craft_run), "--world-file", str(capped), "--out", str(out)]) == 2
    assert "exists and is not empty" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--agent", "modulr"], "unknown agent 'modulr'"),
    (["--world", "crafty"], "unknown world 'crafty'"),
    (["--lr", "-0.001"], "--lr must be > 0"),
    (["--tasks", "make plonk"], "unknown task 'make plonk'"),
    (["--world", "cliff", "--agent", "independent"], "agent 'independent' does not support world 'cliff' (continuous actions)"),
])
def test_train_rejects_bad_values_clearly(args, message, tmp_path, capsys):
    out = tmp_path / "bad"
    assert main(["train", "--out", str(out), *SMALL, *args]) == 2
    assert message in capsys.readouterr().err


def test_typos_in_flags_are_rejected(capsys):
    with pytest.raises(SystemExit) as e:
        main(["train", "--learning-rate", "0.1"])
    assert e.value.code == 2
    assert "--learning-rate" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--num-env", "4"])  # no prefix matching


def test_missing_run_folder_and_corrupt_checkpoint(craft_run, tmp_path, capsys):
    for cmd in (["eval", str(tmp_path / "nope")], ["render", str(tmp_path / "nope"), "--task", "make plank",
                                                     "--out", str(tmp_path / "x.gif")],
                ["train", "--resume", str(tmp_path / "nope")]):
        assert main(cmd) == 2
        assert "no such run folder" in capsys.readouterr().err
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in (runs.CONFIG, runs.METRICS):
        (broken / name).write_bytes((craft_run / name).read_bytes())
    data = (craft_run / runs.CHECKPOINT).read_bytes()
    (broken / runs.CHECKPOINT).write_bytes(data[:1000])
    assert main(["eval", str(broken), "--episodes", "5"]) == 2
    assert "truncated or corrupt" in capsys.readouterr().err
    assert main(["train", "--resume", str(broken), "--episodes", "999"]) == 2
    assert (broken / runs.CHECKPOINT).read_bytes() == data[:1000]
    assert (broken / runs.CONFIG).read_bytes() == (craft_run / runs.CONFIG).read_bytes()
    assert not (broken / runs.EVAL).exists()


def test_render_without_rgb_pictures_errors_clearly(monkeypatch, tmp_path, capsys):
    world_file = register(monkeypatch, tmp_path)
    out = tmp_path / "toy"
    assert main(["train", "--world", "corridor", "--world-file", str(world_file), "--out", str(out), *SMALL]) == 0
    assert main(["render", str(out), "--task", "left", "--out", str(tmp_path / "t.gif")]) == 2
    assert "no rgb rendering" in capsys.readouterr().err
    assert not (tmp_path / "t.gif").exists()
