"""``--obs-norm`` and ``--critic mlp``: running moments, the normalised input, the MLP critic."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from sketchrl.agents.base import ObsBatch, SpecInfo
from sketchrl.agents.config import AgentConfig
from sketchrl.agents.continuous import GaussianModularAgent
from sketchrl.agents.critic import Critic
from sketchrl.agents.joint_continuous import GaussianJointAgent
from sketchrl.agents.normaliser import CLIP, RunningNormaliser
from sketchrl.training.config import TrainConfig


def test_running_moments_equal_the_moments_of_all_rows_seen():
    rng = np.random.default_rng(0)
    parts = [rng.normal(3.0, 2.0, size=(n, 5)) * np.arange(1, 6) for n in (7, 1, 40)]
    norm = RunningNormaliser(5)
    for x in parts:
        norm.update(torch.from_numpy(x).float())
    every = np.concatenate([x.astype(np.float32).astype(np.float64) for x in parts])
    assert norm.count.item() == 48
    np.testing.assert_allclose(norm.mean.numpy(), every.mean(0), rtol=1e-12)
    np.testing.assert_allclose(norm.var.numpy(), every.var(0), rtol=1e-10)
    z = norm(torch.from_numpy(every).float()).double().numpy()
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-5)
    np.testing.assert_allclose(z.std(0), 1.0, rtol=1e-5)


def test_the_map_is_the_identity_before_any_row_and_clips_far_values():
    norm = RunningNormaliser(2)
    x = torch.tensor([[0.5, -3.0]])
    assert norm(x).equal(x)
    norm.update(torch.tensor([[0.0, 0.0], [2.0, 2.0]]))  # mean 1, sd 1
    out = norm(torch.tensor([[1.0, 1000.0], [3.0, -1000.0]]))
    assert out.tolist() == [[0.0, CLIP], [pytest.approx(2.0), -CLIP]]


def info() -> SpecInfo:
    return SpecInfo(num_tasks=2, num_symbols=2, feature_size=3, num_actions=4,
                    sketch_table=np.array([[0], [1]], np.int32), sketch_lengths=np.array([1, 1], np.int32),
                    task_names=("a", "b"), symbol_names=("x", "y"))


@pytest.mark.parametrize("cls", [GaussianModularAgent, GaussianJointAgent])
def test_the_policy_and_the_critic_read_the_normalised_features(cls):
    plain = cls(info(), AgentConfig(hidden=8, obs_norm=False))
    normed = cls(info(), AgentConfig(hidden=8, obs_norm=True))
    x = torch.tensor([[10.0, -4.0, 0.5], [12.0, -6.0, 1.5], [11.0, -5.0, 1.0]])
    obs = ObsBatch(torch.tensor([0, 1, 0]), torch.tensor([0, 1, 1]), features=x)
    assert normed.forward_policy(obs).equal(plain.forward_policy(obs))  # no rows seen: the identity
    normed.observe(obs)
    plain.observe(obs)  # a no-op without --obs-norm
    z = (x - x.mean(0)) / x.std(0, unbiased=False)
    expected = plain.forward_policy(ObsBatch(obs.task, obs.symbol, features=z))
    torch.testing.assert_close(normed.forward_policy(obs), expected)
    assert "normaliser.mean" in normed.state_dict() and "normaliser.mean" not in plain.state_dict()


def test_the_mlp_critic_starts_at_zero_and_has_a_head_per_task():
    critic = Critic("mlp", num_tasks=3, feature_size=4, hidden=6, seed=1)
    obs = ObsBatch(torch.tensor([0, 1, 2, 1]), torch.zeros(4, dtype=torch.long), features=torch.randn(4, 4))
    assert critic(obs).equal(torch.zeros(4))
    with torch.no_grad():
        critic.weight[:, 1] = 1.0
    v = critic(obs)
    assert v[0] == 0 and v[2] == 0 and v[1] != 0 and v[3] != 0
    hidden = critic.torso(obs.features)
    torch.testing.assert_close(v[1], hidden[1].sum())
    same = Critic("mlp", num_tasks=3, feature_size=4, hidden=6, seed=1)
    other = Critic("mlp", num_tasks=3, feature_size=4, hidden=6, seed=2)
    assert all(a.equal(b) for a, b in zip(critic.torso.parameters(), same.torso.parameters(), strict=True))
    assert not critic.torso[0].weight.equal(other.torso[0].weight)


def test_bad_combinations_are_refused_by_name():
    with pytest.raises(ValueError, match="learner"):
        dataclasses.replace(TrainConfig(), critic="mlp", learner="fused").validate()
    from sketchrl.agents.modular import ModularAgent
    from sketchrl.training.learner import Learner
    cfg = dataclasses.replace(TrainConfig(), world="craft", obs_norm=True)
    craft = ModularAgent(info(), AgentConfig(hidden=8))
    with pytest.raises(ValueError, match="--obs-norm is for the continuous agents"):
        Learner(craft, cfg)
