"""The adaptation controller: its Q-learning pieces, and learning the right skill order on the corridor toy."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from sketchrl.agents.base import Agent, ObsBatch
from sketchrl.agents.controller import (
    TERMINATE,
    DecisionReplay,
    LinearQ,
    QSettings,
    choose,
    epsilon,
    q_targets,
)
from sketchrl.agents.policy import CategoricalStop
from sketchrl.training import adaptation as ad
from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from sketchrl.training.evaluate import LoadedRun
from sketchrl.training.learner import Learner
from training_toy import WIDTH, register, stable


# --- the Q-learning pieces -------------------------------------------------------
def test_epsilon_follows_the_authors_schedule():
    assert epsilon(0) == pytest.approx(0.2)
    assert epsilon(500) == pytest.approx(0.15)
    assert epsilon(1000) == pytest.approx(0.1)
    assert epsilon(5000) == pytest.approx(0.1)


def test_choose_never_terminates_at_a_first_decision_and_is_greedy_without_exploration():
    q = torch.tensor([[0.0, 1.0, 5.0], [0.0, 1.0, 5.0]])
    gen = torch.Generator().manual_seed(0)
    assert choose(q, np.array([True, False]), 0.0, gen).tolist() == [1, 2]
    many = choose(q.repeat(500, 1), np.ones(1000, bool), 1.0, gen)
    assert set(many.tolist()) == {0, 1}  # uniform over the skills, never terminate
    ties = choose(torch.zeros(2000, 3), np.zeros(2000, bool), 0.0, gen)
    assert np.bincount(ties, minlength=3).min() > 500  # ties broken at random


def test_q_target_is_reward_plus_discounted_max_of_the_target_net():
    q = LinearQ(2, 3, 2)
    with torch.no_grad():
        q.weight.copy_(torch.tensor([[1.0, 2.0, 0.0, 0.0], [0.0, 0.0, 3.0, -1.0], [0.0, 0.0, 0.0, 0.0]]))
    feats = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    out = q_targets(q, torch.tensor([0, 1]), feats, torch.tensor([0.5, 1.0]), torch.tensor([False, True]), 0.8)
    assert out.tolist() == pytest.approx([0.5 + 0.8 * 2.0, 1.0])


def test_replay_keeps_the_last_decisions_and_the_successful_ones():
    rep = DecisionReplay(2, QSettings(replay=4, replay_good=2))

    def rows(values):
        n = len(values)
        return {"task": np.zeros(n, np.int64), "features": np.array([[v, 0] for v in values], np.float32),
                "choice": np.zeros(n, np.int64), "reward": np.array(values, np.float32),
                "next_features": np.zeros((n, 2), np.float32), "done": np.zeros(n, bool)}

    rep.push_episode(rows([1, 2]), success=True)
    rep.push_episode(rows([3, 4, 5]), success=False)
    assert len(rep) == 4 + 2
    batch = rep.sample(3000, np.random.default_rng(0))
    seen = np.bincount(batch["reward"].numpy().astype(int), minlength=6)
    # "all" keeps 2..5 (1 fell out), "good" keeps 1, 2: 2 is drawn from both, twice as often
    assert seen[0] == 0 and min(seen[1], seen[3], seen[4], seen[5]) > 350 and seen[2] > 1.6 * seen[3]
    restored = DecisionReplay(2, QSettings(replay=4, replay_good=2))
    restored.load_state_dict(rep.state_dict())
    again = restored.sample(3000, np.random.default_rng(0))
    assert torch.equal(again["reward"], batch["reward"])


# --- scripted skills on the corridor ------------------------------------------------
class ScriptedCorridor(Agent):
    """Perfect corridor skills: symbol 0 walks left, symbol 1 right, each STOPs at its end."""

    name = "scripted"

    def __init__(self, info, config):
        super().__init__(info, config)
        self.policy_output = CategoricalStop()
        self.dummy = nn.Parameter(torch.zeros(1))
        self.left = info.symbol_names.index("go left")

    def forward_policy(self, obs: ObsBatch) -> torch.Tensor:
        pos = obs.features[:, :WIDTH].argmax(dim=1)
        going_left = obs.symbol == self.left
        at_end = torch.where(going_left, pos == 0, pos == WIDTH - 1)
        logits = torch.full((len(obs), 3), -20.0)
        logits[:, 0] = torch.where(going_left & ~at_end, 20.0, -20.0)
        logits[:, 1] = torch.where(~going_left & ~at_end, 20.0, -20.0)
        logits[:, 2] = torch.where(at_end, 20.0, -20.0)
        return logits + 0 * self.dummy

    def value(self, obs: ObsBatch) -> torch.Tensor:
        return torch.zeros(len(obs)) + 0 * self.dummy


def scripted_run(monkeypatch, tmp_path) -> LoadedRun:
    world_file = register(monkeypatch, tmp_path)
    monkeypatch.setitem(ad.SKILL_SETS, "scripted", ad.symbol_skills)
    config = TrainConfig(world="corridor", world_file=str(world_file), num_envs=8, threads=1,
                         hold_out=["left right", "right left"])
    from sketchrl.agents.base import SpecInfo
    from sketchrl.training.trainer import build_env
    env = build_env(config, 1, ScriptedCorridor)
    agent = ScriptedCorridor(SpecInfo.from_env(env), config.agent_config())
    state = {"optimizer": Learner(agent, config).optimizer.state_dict(), "counters": {"episodes": 0}}
    return LoadedRun(tmp_path, config, agent, state)


SETTINGS = dict(warmup=100, batch=256, replay=2000, replay_good=500, target_sync=10, epsilon_horizon=50, lr=0.02)


def adapt_config(episodes: int) -> ad.AdaptConfig:
    return ad.AdaptConfig(source="scripted", tasks=["left right", "right left"], episodes=episodes, num_envs=16,
                          batch_transitions=200, iterations_per_round=10, train_skills=False, controller=SETTINGS,
                          progress=False, tensorboard=False)


def features(pos: int, progress: int) -> np.ndarray:
    f = np.zeros(WIDTH + 2, np.float32)
    f[pos], f[WIDTH], f[WIDTH + 1] = 1, progress / 2, 1
    return f[None]


def test_controller_learns_the_skill_order_of_each_task(monkeypatch, tmp_path):
    trainer = ad.AdaptationTrainer(adapt_config(900), tmp_path / "adapt", loaded=scripted_run(monkeypatch, tmp_path))
    assert trainer.skills.names == ("go left", "go right")
    rows = trainer.train()
    assert rows[0]["mean_reward"] < 0.7
    assert rows[-1]["mean_reward"] > 0.8, [r["mean_reward"] for r in rows]
    greedy = trainer.greedy_choices
    assert greedy("left right", features(5, 0), first=True) == ["go left"]
    assert greedy("left right", features(0, 1)) == ["go right"]
    assert greedy("left right", features(WIDTH - 1, 2)) == [TERMINATE]
    assert greedy("right left", features(5, 0), first=True) == ["go right"]
    assert greedy("right left", features(WIDTH - 1, 1)) == ["go left"]
    assert greedy("right left", features(0, 2)) == [TERMINATE]
    weights = trainer.q.weight.detach().clone()
    result = trainer.evaluate(40)  # greedy controller, perfect skills: (almost) every episode succeeds
    assert result["mean_reward"] > 0.95 and min(t["episodes"] for t in result["tasks"].values()) >= 40
    assert torch.equal(trainer.q.weight, weights)


def test_adaptation_resumes_exactly(monkeypatch, tmp_path):
    loaded = scripted_run(monkeypatch, tmp_path)
    whole = ad.AdaptationTrainer(adapt_config(400), tmp_path / "whole", loaded=loaded)
    rows = whole.train()
    assert len(rows) >= 2
    first_round = rows[0]["episodes"]
    part = ad.AdaptationTrainer(adapt_config(first_round), tmp_path / "part", loaded=scripted_run(monkeypatch, tmp_path))
    part.train()
    resumed = ad.AdaptationTrainer(adapt_config(400), tmp_path / "part", resume=True,
                                   loaded=scripted_run(monkeypatch, tmp_path))
    resumed.train()
    assert stable(runs.read_metrics(tmp_path / "whole")) == stable(runs.read_metrics(tmp_path / "part"))
    assert torch.equal(whole.q.weight, resumed.q.weight)
