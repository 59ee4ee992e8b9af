"""Inputs that must be refused and data that must survive (issue 14, items 9-11).

* every float setting rejects NaN and +-inf (config validation and the CLI's flags);
* a non-finite loss or gradient stops training before the optimiser step: no NaN
  weights, the last good checkpoint untouched, a clear message, exit status 2;
* a resume checks the metrics rows its checkpoint covers before training, and
  reports the trailing lines it drops in one line;
* a checkpoint that is not ours (a pickle carrying code) is refused as unsafe,
  never executed, and torch's advice to retry with weights_only=False is not passed on.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pickle

import pytest
import torch

from sketchrl.cli import main
from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from sketchrl.training.learner import Learner, NonFiniteError
from sketchrl.training.runs import CheckpointError, RunFolderError, load_checkpoint
from sketchrl.training.trainer import Trainer, resume
from training_toy import toy_configs


@pytest.fixture
def toy(monkeypatch, tmp_path):
    return toy_configs(monkeypatch, tmp_path, episodes=200)


# --- item 9: non-finite numbers ------------------------------------------------------------
FLOAT_FIELDS = [f.name for f in dataclasses.fields(TrainConfig) if "float" in str(f.type)]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", FLOAT_FIELDS)
def test_every_float_setting_rejects_nan_and_inf(name, bad):
    with pytest.raises(ValueError, match=f"--{name.replace('_', '-')} must be a finite number"):
        dataclasses.replace(TrainConfig(), **{name: bad}).validate()


@pytest.mark.parametrize("flag,value", [("--lr", "inf"), ("--stop-bias", "nan"), ("--gamma", "-inf")])
def test_cli_refuses_non_finite_flags_in_one_line(flag, value, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["train", f"{flag}={value}"])  # "=": argparse reads a bare "-inf" as an option
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"sketchrl train: error: argument {flag}: expected a finite number, got {value!r} "
                   f"(see 'sketchrl train --help')"]


def test_a_non_finite_loss_stops_before_the_step_and_keeps_the_checkpoint(toy, tmp_path, monkeypatch):
    t = Trainer(toy(episodes=200), tmp_path / "run")
    t.train()
    ck = tmp_path / "run" / runs.CHECKPOINT
    before = ck.read_bytes()
    weights = [p.detach().clone() for p in t.agent.parameters()]
    rows_before = (tmp_path / "run" / runs.METRICS).read_text()

    real_total = Learner._total
    monkeypatch.setattr(Learner, "_total", lambda self, *a: real_total(self, *a) * math.nan)
    trainer = Trainer(toy(episodes=400), tmp_path / "run", resume=True)
    with pytest.raises(NonFiniteError, match=r"training stopped in round \d+: the loss is nan .*"
                                             r"checkpoint of round \d+ .* is kept unchanged"):
        trainer.train()
    assert ck.read_bytes() == before
    assert (tmp_path / "run" / runs.METRICS).read_text() == rows_before
    for p, q in zip(trainer.agent.parameters(), weights, strict=True):
        assert torch.isfinite(p).all() and torch.equal(p.detach(), q)


def test_a_non_finite_gradient_is_caught_too(toy, tmp_path, monkeypatch):
    import sketchrl.training.learner as learner_module

    monkeypatch.setattr(learner_module, "clip_grad_norm", lambda params, clip: math.inf)
    t = Trainer(toy(), tmp_path / "run")
    with pytest.raises(NonFiniteError, match="the gradient norm is inf.*no checkpoint was written"):
        t.train()
    assert not (tmp_path / "run" / runs.CHECKPOINT).exists()
    assert all(torch.isfinite(p).all() for p in t.agent.parameters())


def test_train_command_exits_2_with_the_message(toy, tmp_path, monkeypatch, capsys):
    import sketchrl.training.learner as learner_module

    monkeypatch.setattr(learner_module, "clip_grad_norm", lambda params, clip: math.nan)
    cfg = toy()
    code = main(["train", "--world", "corridor", "--world-file", cfg.world_file, "--episodes", "100",
                 "--num-envs", "16", "--batch-transitions", "200", "--hidden", "16", "--progress", "off",
                 "--tensorboard", "false", "--out", str(tmp_path / "cli")])
    assert code == 2
    err = capsys.readouterr().err
    assert "sketchrl train: error: training stopped in round 1: the gradient norm is nan" in err


# --- item 10: metrics rows the checkpoint covers ------------------------------------------------
def _trained(toy, tmp_path):
    t = Trainer(toy(episodes=300), tmp_path / "run")
    t.train()
    return tmp_path / "run", t.round


@pytest.mark.parametrize("damage", ["garbage", "missing key", "wrong round", "other run"])
def test_resume_refuses_damaged_covered_rows_before_training(toy, tmp_path, damage):
    run, rounds = _trained(toy, tmp_path)
    assert rounds >= 2
    path = run / runs.METRICS
    lines = path.read_text().splitlines()
    row = json.loads(lines[1])
    if damage == "garbage":
        lines[1] = lines[1][: len(lines[1]) // 2]
    elif damage == "missing key":
        del row["task_reward"]
        lines[1] = json.dumps(row)
    elif damage == "wrong round":
        row["round"] = 7
        lines[1] = json.dumps(row)
    else:
        last = json.loads(lines[-1])
        last["episodes"] += 5
        lines[-1] = json.dumps(last)
    path.write_text("\n".join(lines) + "\n")
    damaged = path.read_text()
    ck = (run / runs.CHECKPOINT).read_bytes()
    with pytest.raises(RunFolderError, match="cannot resume"):
        resume(run, {"episodes": 600})
    assert path.read_text() == damaged and (run / runs.CHECKPOINT).read_bytes() == ck


def test_resume_drops_torn_and_extra_lines_and_says_so_in_one_line(toy, tmp_path):
    run, rounds = _trained(toy, tmp_path)
    path = run / runs.METRICS
    lines = path.read_text().splitlines()
    extra = json.loads(lines[-1])
    extra["round"] += 1
    path.write_text("\n".join(lines) + "\n" + json.dumps(extra) + "\n" + '{"round": 9, "upd')
    t = Trainer(toy(episodes=600), run, resume=True)
    assert t.resume_note == (f"resume: dropped 2 line(s) of metrics.jsonl after round {rounds} "
                             f"(1 torn, 1 past the checkpoint); they are re-run from the checkpoint")
    t.train()
    rows = runs.read_metrics(run)
    assert [r["round"] for r in rows] == list(range(1, len(rows) + 1))


# --- item 11: checkpoints that are not ours ----------------------------------------------------
class Payload:
    """Unpickling this would run a shell command that creates a marker file."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("how", ["raw pickle", "torch.save"])
def test_a_pickle_carrying_code_is_refused_as_unsafe_and_never_runs(tmp_path, how):
    marker = tmp_path / "executed"
    ck = tmp_path / runs.CHECKPOINT
    payload = {"format": runs.CHECKPOINT_FORMAT, "agent": Payload(marker)}
    if how == "raw pickle":
        ck.write_bytes(pickle.dumps(payload))
    else:
        torch.save(payload, ck)
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(ck)
    message = str(exc.value)
    assert "not a sketchrl checkpoint: it holds unsafe content" in message
    assert "weights_only" not in message and "truncated" not in message
    assert not marker.exists()


def test_eval_command_reports_an_unsafe_checkpoint_in_one_line(toy, tmp_path, capsys):
    run, _ = _trained(toy, tmp_path)
    marker = tmp_path / "executed"
    torch.save({"format": 1, "agent": Payload(marker)}, run / runs.CHECKPOINT)
    assert main(["eval", str(run), "--episodes", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sketchrl eval: error: ")
    assert "unsafe content" in err[0] and "weights_only" not in err[0]
    assert not marker.exists()


def test_garbage_is_corrupt_not_unsafe_and_torch_advice_is_dropped(tmp_path):
    ck = tmp_path / runs.CHECKPOINT
    ck.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError) as exc:
        load_checkpoint(ck)
    assert "truncated or corrupt" in str(exc.value) and "weights_only" not in str(exc.value)
