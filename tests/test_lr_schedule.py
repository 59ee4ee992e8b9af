"""``--lr-decay-start/--lr-decay-end/--lr-final``: a linear step-size decay over the run's env steps."""

from __future__ import annotations

import json

import pytest
import torch

from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from sketchrl.training.learner import scheduled_lr
from sketchrl.training.trainer import Trainer, fork, resume
from test_sampler_forward import assert_resume_equals_uninterrupted, toy  # noqa: F401
from training_toy import stable, toy_toml


def test_scheduled_lr_known_answers():
    cfg = TrainConfig(lr=0.001, lr_decay_start=1000, lr_decay_end=3000, lr_final=0.0002)
    assert scheduled_lr(cfg, 0) == 0.001
    assert scheduled_lr(cfg, 1000) == 0.001
    assert scheduled_lr(cfg, 2000) == pytest.approx(0.0006)  # halfway from 0.001 to 0.0002
    assert scheduled_lr(cfg, 2500) == pytest.approx(0.0004)
    assert scheduled_lr(cfg, 3000) == 0.0002
    assert scheduled_lr(cfg, 10**9) == 0.0002
    assert scheduled_lr(TrainConfig(lr=0.001), 10**9) == 0.001  # lr_decay_end 0: constant


@pytest.mark.parametrize(("fields", "message"), [
    ({"lr_decay_start": 500, "lr_decay_end": 500}, r"--lr-decay-end must be 0 \(no decay\) or above --lr-decay-start \(500\), got 500"),
    ({"lr_decay_end": 100, "lr_final": 0.01}, r"--lr-final must be in \[0, --lr\]"),
    ({"lr_decay_start": -1}, r"--lr-decay-start must be an integer >= 0, got -1"),
])
def test_bad_schedules_are_refused_by_name(fields, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**fields).validate()


def test_the_optimiser_steps_with_the_scheduled_lr(toy, tmp_path):  # noqa: F811
    cfg = toy(lr_decay_start=0, lr_decay_end=2000, lr_final=0.0)
    t = Trainer(cfg, tmp_path / "run")
    seen = []
    step = t.learner.optimizer.step

    def spy(*a, **kw):
        seen.append((t.transitions, t.learner.optimizer.param_groups[0]["lr"]))
        return step(*a, **kw)
    t.learner.optimizer.step = spy
    t.train()
    assert len(seen) > 3 and t.transitions > 2000
    for transitions, lr in seen:
        assert lr == pytest.approx(scheduled_lr(cfg, transitions))
    assert seen[0][1] == cfg.lr and seen[-1][1] == 0.0


def test_a_decaying_run_resumes_as_if_uninterrupted(toy, tmp_path):  # noqa: F811
    cfg = toy(lr_decay_start=300, lr_decay_end=1500, lr_final=0.0001)
    full = Trainer(cfg, tmp_path / "full")
    full.train()
    rows = runs.read_metrics(tmp_path / "full")
    assert_resume_equals_uninterrupted(cfg, tmp_path / "part", full, rows)


def test_a_fork_may_start_a_decay_and_records_it(toy, tmp_path):  # noqa: F811
    source = tmp_path / "source"
    Trainer(toy(episodes=450), source).train()
    same = tmp_path / "same.toml"
    same.write_text(toy_toml())
    constant = fork(source, tmp_path / "constant", str(same), {"episodes": 900})
    constant.train()
    decayed = fork(source, tmp_path / "decayed", str(same),
                   {"episodes": 900, "lr_decay_start": constant.transitions // 4, "lr_decay_end": constant.transitions // 2})
    start = decayed.round
    assert decayed.config.lr_final == 0.0
    decayed.train()
    rows = stable(runs.read_metrics(tmp_path / "decayed"))
    assert rows[:start] == stable(runs.read_metrics(source))
    assert rows[start:] != stable(runs.read_metrics(tmp_path / "constant"))[start:]
    record = json.loads((tmp_path / "decayed" / runs.FORK).read_text())
    assert record["lr_decay_end"] == constant.transitions // 2 and "lr_decay_end" not in json.loads(
        (tmp_path / "constant" / runs.FORK).read_text())
    # past the end the weights stop moving: lr_final 0
    before = [p.detach().clone() for p in decayed.agent.parameters()]
    again = resume(tmp_path / "decayed", {"episodes": 1200})
    again.train()
    for p, q in zip(before, again.agent.parameters(), strict=True):
        assert torch.equal(p, q)
