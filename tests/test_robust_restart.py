"""Restart on collapse (``--restart-below``) on the toy corridor: the trigger on synthetic round rewards,
fresh weights from the (seed, restart) stream, fresh optimiser and curriculum, episodes kept, exact resume."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from sketchrl.rng import stream_seed
from sketchrl.training import runs
from sketchrl.training.trainer import RoundStats, Trainer, build_agent_for, resume
from training_toy import stable, toy_configs


@pytest.fixture
def toy(monkeypatch, tmp_path):
    return toy_configs(monkeypatch, tmp_path, curriculum="none")


def stats_with(rewards: list[float]) -> RoundStats:
    """A round whose task i had mean reward ``rewards[i]`` (NaN: not drawn)."""
    s = RoundStats(len(rewards), 1)
    for i, r in enumerate(rewards):
        if not np.isnan(r):
            s.reward_sum[i], s.reward_n[i] = 10 * r, 10
    return s


def test_the_trigger_on_synthetic_round_rewards(toy, tmp_path):
    t = Trainer(toy(restart_below=2e-3, max_restarts=3), tmp_path / "run")
    assert t._collapsed(stats_with([0.0, 0.0, 0.0, np.nan]))  # undrawn counts 0
    assert t._collapsed(stats_with([0.001, 0.0, 0.002, 0.0]))  # mean 7.5e-4 < 2e-3
    assert not t._collapsed(stats_with([0.01, 0.0, 0.0, 0.0]))  # mean 2.5e-3
    t.attempt_rounds = 1  # only the first round of an attempt is judged
    assert not t._collapsed(stats_with([0.0] * 4))
    t.attempt_rounds, t.restarts = 0, 3  # at most max_restarts
    assert not t._collapsed(stats_with([0.0] * 4))
    off = Trainer(toy(), tmp_path / "off")  # tau = 0 (the default): never
    assert not off._collapsed(stats_with([0.0] * 4))


def test_a_restart_draws_fresh_weights_optimiser_and_curriculum_and_keeps_the_episodes(toy, tmp_path):
    cfg = toy(restart_below=1.5, max_restarts=2, curriculum="length+weight", episodes=10_000)
    t = Trainer(cfg, tmp_path / "run")
    row = t._round(None)
    assert row["restart"] == 1 and t.restarts == 1 and t.attempt_rounds == 0
    assert t.episodes == row["episodes"] > 0 and t.round == 1
    fresh = build_agent_for(dataclasses.replace(cfg, seed=stream_seed(cfg.seed, 2, 1)), t.env)
    for p, q in zip(t.agent.parameters(), fresh.parameters(), strict=True):
        assert torch.equal(p, q)
    initial = build_agent_for(cfg, t.env)  # the run's first weights differ from the restart's
    assert any(not torch.equal(p, q) for p, q in zip(initial.parameters(), fresh.parameters(), strict=True))
    assert t.learner.optimizer.state_dict()["state"] == {}
    assert t.curriculum.rounds == 0 and t.curriculum.l_max == 1 and not t.curriculum.rewards.any()
    assert t._round(None)["restart"] == 2
    third = t._round(None)
    assert "restart" not in third and t.restarts == 2 and t.attempt_rounds == 1
    assert third["round"] == 3 and third["episodes"] > row["episodes"]


def test_a_healthy_first_round_trains_exactly_as_without_the_option(toy, tmp_path):
    a = Trainer(toy(restart_below=1e-9), tmp_path / "a")
    a.train()
    b = Trainer(toy(), tmp_path / "b")
    b.train()
    rows = stable(runs.read_metrics(tmp_path / "a"))
    assert rows == stable(runs.read_metrics(tmp_path / "b")) and all("restart" not in r for r in rows)


def test_resume_after_a_restart_equals_the_uninterrupted_run(toy, tmp_path):
    cfg = toy(restart_below=1.5, max_restarts=1, episodes=900)
    full = Trainer(cfg, tmp_path / "full")
    full.train()
    part = Trainer(cfg, tmp_path / "part")
    part._round(None)  # the restart happens here
    part._round(None)
    part.logger.close()
    resumed = resume(tmp_path / "part")
    assert resumed.restarts == 1
    assert stable(runs.read_metrics(tmp_path / "part")) == stable(runs.read_metrics(tmp_path / "full"))
    for p, q in zip(full.agent.parameters(), resumed.agent.parameters(), strict=True):
        assert torch.equal(p, q)


def test_a_checkpoint_without_restart_counters_resumes_as_past_its_first_round(toy, tmp_path):
    t = Trainer(toy(restart_below=1.5), tmp_path / "run")
    state = t.state_dict()
    state["counters"] = {k: v for k, v in state["counters"].items() if k not in ("restarts", "attempt_rounds")}
    state["counters"]["round"] = 4
    t._restore(state)
    assert t.restarts == 0 and t.attempt_rounds == 4
    assert not t._collapsed(stats_with([0.0] * 4))


def test_resume_with_advance_patience_equals_the_uninterrupted_run(toy, tmp_path):
    # floor 0 and patience 2: the level's round count decides every advance, across the checkpoint
    cfg = toy(curriculum="length+weight", advance_patience=2, advance_floor=0.0, r_good=1.0, episodes=900)
    full = Trainer(cfg, tmp_path / "full")
    full.train()
    part = Trainer(cfg, tmp_path / "part")
    part._round(None)  # one round at l_max 1: the count (1) is only in the checkpoint
    part.logger.close()
    resume(tmp_path / "part")
    rows = stable(runs.read_metrics(tmp_path / "full"))
    assert stable(runs.read_metrics(tmp_path / "part")) == rows
    assert [r["l_max"] for r in rows[:3]] == [1, 1, 2]
