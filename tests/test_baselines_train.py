"""Joint and independent agents through the real trainer on the corridor toy world."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sketchrl.agents.independent import IndependentAgent
from sketchrl.agents.joint import JointAgent
from sketchrl.training.config import TrainConfig
from sketchrl.training.trainer import Trainer
from training_toy import register


def config(world_file, agent: str, episodes: int = 6000) -> TrainConfig:
    return TrainConfig(world="corridor", world_file=str(world_file), agent=agent, seed=0, num_envs=32,
                       batch_transitions=200, updates_per_round=10, episodes=episodes, curriculum="none",
                       progress=False, tensorboard=False, threads=1)


@pytest.mark.parametrize("agent,cls", [("joint", JointAgent), ("independent", IndependentAgent)])
def test_baseline_trains_through_the_trainer_and_learns_above_chance(agent, cls, monkeypatch, tmp_path):
    world_file = register(monkeypatch, tmp_path)
    trainer = Trainer(config(world_file, agent), tmp_path / agent)
    assert isinstance(trainer.agent, cls)
    rows = trainer.train()
    assert rows[-1]["episodes"] >= 6000
    # the first round is (close to) the untrained policy; the last rounds must be clearly better
    first = rows[0]["mean_reward"]
    last = float(np.mean([r["mean_reward"] for r in rows[-3:]]))
    assert first < 0.4
    assert last > first + 0.15, (first, last)
    run = tmp_path / agent
    assert json.loads((run / "config.json").read_text())["agent"] == agent
    logged = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(logged) == len(rows) and logged[-1]["mean_reward"] == rows[-1]["mean_reward"]
    assert (run / "checkpoint.pt").is_file()


def test_independent_runs_on_collapsed_sketches_with_a_100_step_subtask_cap(monkeypatch, tmp_path):
    world_file = register(monkeypatch, tmp_path)
    trainer = Trainer(config(world_file, "independent"), tmp_path / "ind")
    env = trainer.env
    assert env.collapse_sketches and env.max_subtask_steps == 100
    assert env.num_symbols == env.num_tasks == 4
    assert trainer.agent.policies.num_symbols == 4
    joint = Trainer(config(world_file, "joint"), tmp_path / "joint")
    assert not joint.env.collapse_sketches and joint.env.max_subtask_steps == 15
    # corridor: its features + 2 sketch positions x 2 symbols
    assert joint.env.spec.max_sketch_length == 2 and len(joint.env.spec.symbols) == 2
    assert joint.agent.input_size == joint.env.world.feature_size + 2 * 2


def test_joint_resume_continues_from_the_checkpoint(monkeypatch, tmp_path):
    world_file = register(monkeypatch, tmp_path)
    run = tmp_path / "joint"
    first = Trainer(config(world_file, "joint", episodes=600), run)
    first.train()
    resumed = Trainer(config(world_file, "joint", episodes=1200), run, resume=True)
    assert resumed.episodes == first.episodes and resumed.round == first.round
    for a, b in zip(first.agent.state_dict().values(), resumed.agent.state_dict().values(), strict=True):
        assert (a == b).all()
