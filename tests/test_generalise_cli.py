"""``sketchrl zeroshot | adapt`` end to end on tiny held-out craft runs."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from sketchrl.cli import main
from sketchrl.training import adaptation as ad
from sketchrl.training import runs

SMALL = ["--episodes", "150", "--num-envs", "16", "--batch-transitions", "150", "--updates-per-round", "3",
         "--hidden", "16", "--progress", "false", "--tensorboard", "false"]
HOLD = ["--hold-out", "make bed", "make axe"]
ADAPT_SMALL = ["--episodes", "60", "--num-envs", "16", "--batch-transitions", "200", "--iterations-per-round", "2",
               "--progress", "false", "--tensorboard", "false"]


@pytest.fixture(scope="module")
def held_out_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("gen")
    out = {}
    for agent in ("modular", "joint", "independent", "option-critic"):
        out[agent] = root / agent
        assert main(["train", "--world", "craft", "--agent", agent, "--seed", "1", "--out", str(out[agent]),
                     *HOLD, *SMALL]) == 0
    return out


def test_zeroshot_writes_zeroshot_json_and_trains_nothing(held_out_runs, capsys):
    run = held_out_runs["modular"]
    before = runs.load_checkpoint(run / runs.CHECKPOINT)["agent"]
    assert main(["zeroshot", str(run), "--episodes", "20"]) == 0
    out = capsys.readouterr().out
    assert "make bed" in out and "make axe" in out and "success" in out
    result = json.loads((run / runs.ZEROSHOT).read_text())
    assert result["hold_out"] == ["make bed", "make axe"] and set(result["tasks"]) == {"make bed", "make axe"}
    assert result["tasks"]["make bed"]["episodes"] == 20
    after = runs.load_checkpoint(run / runs.CHECKPOINT)["agent"]
    assert all(torch.equal(before[k], after[k]) for k in before)


def test_zeroshot_feeds_the_joint_agent_the_new_sketch_and_refuses_independent(held_out_runs, capsys):
    assert main(["zeroshot", str(held_out_runs["joint"]), "--episodes", "10"]) == 0
    assert (held_out_runs["joint"] / runs.ZEROSHOT).is_file()
    assert main(["zeroshot", str(held_out_runs["independent"])]) == 2
    assert "no zero-shot" in capsys.readouterr().err


def test_adapt_modular_writes_its_folder_and_resumes(held_out_runs, capsys):
    run = held_out_runs["modular"]
    assert main(["adapt", str(run), *ADAPT_SMALL]) == 0
    folder = run / ad.ADAPT_DIR
    assert {p.name for p in folder.iterdir()} >= {ad.ADAPT_CONFIG, runs.METRICS, runs.CHECKPOINT}
    rows = runs.read_metrics(folder)
    assert rows[-1]["episodes"] >= 60 and set(rows[-1]["task_reward"]) == {"make bed", "make axe"}
    assert "q" in rows[-1]["losses"]
    config = json.loads((folder / ad.ADAPT_CONFIG).read_text())
    assert config["tasks"] == ["make bed", "make axe"] and config["controller"]["discount"] == 0.8
    capsys.readouterr()
    assert main(["adapt", str(run), "--resume", "--episodes", str(rows[-1]["episodes"] + 30),
                 "--progress", "false"]) == 0
    assert len(runs.read_metrics(folder)) > len(rows)
    assert [s["episodes"] for s in runs.read_machine(folder)] == [0, rows[-1]["episodes"]]  # start, resume
    assert main(["adapt", str(run), "--evaluate", "5"]) == 0
    assert set(json.loads((folder / runs.EVAL).read_text())["tasks"]) == {"make bed", "make axe"}
    assert len(runs.read_machine(folder)) == 2  # evaluating is no start
    assert main(["adapt", str(run), *ADAPT_SMALL]) == 2  # the folder exists
    assert "--resume" in capsys.readouterr().err


def test_adapt_independent_learns_from_scratch_and_joint_is_refused(held_out_runs, capsys):
    run = held_out_runs["independent"]
    assert main(["adapt", str(run), "--episodes", "100", "--progress", "false", "--tensorboard", "false"]) == 0
    config = runs.read_config(run / ad.ADAPT_DIR)
    assert config.tasks == ["make bed", "make axe"] and config.hold_out is None and config.agent == "independent"
    assert config.init_from is None  # from scratch
    summary = capsys.readouterr().out.split("adaptation episodes")[-1]
    assert "make bed" in summary and "make plank" not in summary
    from sketchrl.experiments.tables import adaptation_reward
    from sketchrl.training.runs import load_run
    rows = runs.read_metrics(run / ad.ADAPT_DIR)
    last = rows[-1]["task_reward"]
    expected = sum(last[t] or 0.0 for t in ("make bed", "make axe")) / 2
    assert adaptation_reward(load_run(run)) == expected
    capsys.readouterr()
    assert main(["adapt", str(run), "--evaluate", "20"]) == 0  # the from-scratch run evaluated like `sketchrl eval`
    written = json.loads((run / ad.ADAPT_DIR / "eval.json").read_text())
    assert set(written["tasks"]) == {"make bed", "make axe"} and written["episodes"] == 20
    assert "make bed" in capsys.readouterr().out
    assert main(["adapt", str(held_out_runs["joint"]), *ADAPT_SMALL]) == 2
    assert "no adaptation" in capsys.readouterr().err


def test_inspect_writes_figures_and_a_summary(held_out_runs, capsys, tmp_path):
    out = tmp_path / "insp"
    assert main(["inspect", str(held_out_runs["modular"]), "--symbol", "get wood", "--episodes", "10",
                 "--out", str(out)]) == 0
    assert (out / "inspect_get_wood.png").is_file()
    summary = (out / "summary.md").read_text()
    assert "get wood" in summary and "meet subgoal" in summary
    data = json.loads((out / "inspect.json").read_text())
    assert data["symbols"][0]["symbol"] == "get wood" and data["symbols"][0]["stops"] > 0
    assert main(["inspect", str(held_out_runs["modular"]), "--symbol", "fly"]) == 2
    assert "unknown symbol" in capsys.readouterr().err
    assert main(["inspect", str(held_out_runs["independent"]), "--all"]) == 2


def test_adapt_option_critic_retrains_from_its_options(held_out_runs, capsys, tmp_path):
    from sketchrl.training.trainer import Trainer
    run = held_out_runs["option-critic"]
    source = runs.read_config(run)
    config = ad.retrain_config(source, run, ["make bed"], 100)
    assert config.init_from == str(run) and config.tasks == ["make bed"] and config.hold_out is None
    trained = runs.load_checkpoint(run / runs.CHECKPOINT)["agent"]
    start = Trainer(config, tmp_path / "adapt").agent.state_dict()
    assert set(start) == set(trained)
    for key, value in trained.items():  # every weight (options, terminations, Q over options) is the run's
        assert torch.equal(start[key], value), key
    fresh = Trainer(dataclasses.replace(config, init_from=None), tmp_path / "fresh").agent.state_dict()
    assert any(not torch.equal(fresh[key], value) for key, value in trained.items())  # the run did learn
    assert main(["adapt", str(run), "--episodes", "100", "--progress", "false", "--tensorboard", "false"]) == 0
    assert "from the run's weights" in capsys.readouterr().out
    adapted = runs.read_config(run / ad.ADAPT_DIR)
    assert adapted.agent == "option-critic" and adapted.init_from == str(run)
    assert adapted.tasks == ["make bed", "make axe"]
