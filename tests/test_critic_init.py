"""``--critic-init``: the linear critics start at zero (ours) or as the authors' code started them.

The authors' critic (``baseline: state``) is ``net.mlp(t_input, (1,))``: one
linear layer with unit-scaling weights over the critic's input, zero bias; for
the joint baseline that input is the policy's, features ++ sketch one-hot.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sketchrl.agents.base import ObsBatch, SpecInfo
from sketchrl.agents.config import AgentConfig
from sketchrl.agents.critic import Critic, critic_seed
from sketchrl.agents.joint import JointAgent, sketch_onehot
from sketchrl.agents.modular import ModularAgent
from sketchrl.env import make_sketch_env
from sketchrl.training import runs
from sketchrl.training.trainer import Trainer
from test_ac_gradient import autograd, craft_batch
from test_sampler_forward import assert_deterministic_and_resumable, toy  # noqa: F401  (toy: the corridor fixture)
from training_toy import stable


def test_unit_scaling_draws_the_authors_bound_and_zero_biases():
    c = Critic("state+task", num_tasks=10, feature_size=1075, seed=critic_seed(3), init="unit-scaling")
    bound = 1.43 * math.sqrt(3.0 / 1075)
    w = c.weight.detach().numpy().ravel()
    assert w.shape == (10 * 1075,)
    assert np.abs(w).max() <= bound and np.abs(w).max() > 0.99 * bound
    assert np.std(w) == pytest.approx(bound / math.sqrt(3.0), rel=0.03)  # U(-b, b) has sd b / sqrt(3)
    assert float(c.bias.detach().abs().max()) == 0.0
    again = Critic("state+task", num_tasks=10, feature_size=1075, seed=critic_seed(3), init="unit-scaling")
    other = Critic("state+task", num_tasks=10, feature_size=1075, seed=critic_seed(4), init="unit-scaling")
    assert torch.equal(c.weight, again.weight) and not torch.equal(c.weight, other.weight)


def test_zeros_is_the_default_and_the_scalar_kinds_start_at_zero_either_way():
    assert float(Critic("state+task", 5, 12).weight.detach().abs().max()) == 0.0
    for kind in ("task", "none"):
        c = Critic(kind, 5, 12, init="unit-scaling")
        assert c.weight is None and float(c.bias.detach().abs().max()) == 0.0


def test_the_critic_draws_on_its_own_stream_so_the_policy_is_unchanged():
    env = make_sketch_env("maze", 4)
    info = SpecInfo.from_env(env)
    plain = ModularAgent(info, AgentConfig(seed=2))
    authors = ModularAgent(info, AgentConfig(seed=2, critic_init="unit-scaling"))
    for p, q in zip(plain.policies.parameters(), authors.policies.parameters(), strict=True):
        assert torch.equal(p, q)
    assert float(authors.critic.weight.detach().abs().max()) > 0.1  # maze: bound 1.43 * sqrt(3 / 12) = 0.715


def test_the_joint_agents_authors_critic_reads_features_and_sketch():
    env = make_sketch_env("maze", 4)
    info = SpecInfo.from_env(env)
    agent = JointAgent(info, AgentConfig(seed=0, critic_init="unit-scaling"))
    f = info.feature_size
    code = sketch_onehot(info.sketch_table, info.num_symbols)
    assert agent.critic.feature_size == f + code.shape[1]
    features = torch.rand(2, f, generator=torch.Generator().manual_seed(0))
    task = torch.tensor([0, 2])  # room 1 (left, left) and room 3 (right, down): same features, other sketch
    obs = ObsBatch(task=task, symbol=torch.zeros_like(task), features=torch.cat([features[:1], features[:1]]))
    with torch.no_grad():
        w = agent.critic.weight.view(info.num_tasks, f + code.shape[1])
        want = [float(w[t] @ torch.cat([features[0], torch.from_numpy(code[t])]) + agent.critic.bias[t])
                for t in (0, 2)]
        got = agent.value(obs)
    assert got.tolist() == pytest.approx(want, abs=1e-6)
    plain = JointAgent(info, AgentConfig(seed=0))
    assert plain.critic.feature_size == f and float(plain.value(obs).detach().abs().max()) == 0.0


@pytest.mark.parametrize("world", ["craft", "maze"])
def test_fused_gradients_equal_autograd_when_the_joint_critic_reads_the_sketch(world):
    agent, obs, action, returns, mask = craft_batch("state+task", seed=3, world=world, agent_cls=JointAgent,
                                                    critic_init="unit-scaling")
    assert agent.critic_reads_sketch
    coefs = dict(scale=1.0 / len(obs), entropy_coef=0.01, critic_coef=1.0, moves=False)
    want_losses, want = autograd(agent, obs, action, returns, mask, **coefs)
    losses, grads = agent.ac_gradients(obs, action, returns, mask, **coefs)
    for key in want_losses:
        assert losses[key] == pytest.approx(want_losses[key], rel=1e-5, abs=1e-5), key
    for p, g in grads.items():
        dense = g.to_dense() if g.is_sparse else g
        assert float((dense - want[p]).abs().max()) <= 2e-5 * (float(want[p].abs().max()) + 1e-12)
    sketch_part = want[agent.critic.weight].view(agent.info.num_tasks, -1)[:, agent.info.feature_size:]
    assert float(sketch_part.abs().max()) > 0  # the sketch slots' weights learn


def test_refusals_name_the_setting(toy):  # noqa: F811
    with pytest.raises(ValueError, match="--critic-init must be one of"):
        toy(critic_init="ones").validate()
    with pytest.raises(ValueError, match="--critic-init.*not --critic mlp"):
        toy(critic_init="unit-scaling", critic="mlp").validate()
    with pytest.raises(ValueError, match="unknown critic init"):
        Critic("state", 2, 3, init="normal")


def test_runs_with_the_authors_critic_are_deterministic_and_resume_exactly(toy, tmp_path):  # noqa: F811
    _, rows = assert_deterministic_and_resumable(toy(agent="joint", critic_init="unit-scaling"), tmp_path)
    zeros = Trainer(toy(agent="joint"), tmp_path / "zeros")
    zeros.train()
    assert stable(runs.read_metrics(tmp_path / "zeros")) != stable(rows)  # the option changes the run
