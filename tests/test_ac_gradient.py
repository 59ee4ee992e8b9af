"""``--learner fused``: the one-kernel actor-critic gradient (agents/ac_gradient.py) against autograd,
and the trainer with it (determinism, exact resume, refusals)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sketchrl.agents.ac_gradient import CRITIC_LAYOUT
from sketchrl.agents.joint import JointAgent
from sketchrl.agents.modular import ModularAgent
from sketchrl.agents.policy import CategoricalStop, GaussianStop
from sketchrl.training import runs
from sketchrl.training.learner import Learner, actor_critic_losses
from sketchrl.training.trainer import Trainer
from test_sampler_forward import assert_resume_equals_uninterrupted, observed, toy  # noqa: F401  (toy: the corridor fixture)
from training_toy import stable


def craft_batch(critic: str, seed: int = 0, n: int = 64, steps: int = 6, world: str = "craft",
                agent_cls: type = ModularAgent, **config):
    """An agent with perturbed weights and critic, and a batch of real observations (sparse where the world has them)."""
    sparse = world == "craft"
    agent, buf = observed(world, agent_cls, n, steps, seed, sparse=sparse, critic=critic, **config)
    rng = np.random.default_rng(seed)
    parts = [buf.view(slot) for slot in range(steps)]
    obs = parts[0]
    keys = ("active_indices", "active_values", "active_counts") if sparse else ("features",)
    for key in ("task", "symbol", *keys):
        setattr(obs, key, torch.cat([getattr(p, key) for p in parts]))
    rows = len(obs)
    action = torch.from_numpy(rng.integers(0, agent.info.num_actions, rows))
    returns = torch.from_numpy(rng.uniform(-0.5, 1.0, rows).astype(np.float32))
    mask = torch.from_numpy(rng.random(rows) > 0.2)
    return agent, obs, action, returns, mask


def autograd(agent, obs, action, returns, mask, scale, entropy_coef, critic_coef, moves):
    agent.zero_grad(set_to_none=True)
    logits = agent.forward_policy(obs)
    values = agent.value(obs)
    actor, critic, entropy = actor_critic_losses(CategoricalStop(), logits, values, action, returns, mask,
                                                 "moves" if moves else "all")
    (scale * (actor - entropy_coef * entropy + critic_coef * critic)).backward()
    grads = {p: (p.grad.to_dense() if p.grad.is_sparse else p.grad).clone() for p in agent.parameters()}
    return {k: float(v.detach()) for k, v in zip(("actor", "critic", "entropy"), (actor, critic, entropy), strict=True)}, grads


@pytest.mark.parametrize("critic", CRITIC_LAYOUT)
@pytest.mark.parametrize("moves", [False, True])
@pytest.mark.parametrize("world", ["craft", "maze"])
@pytest.mark.parametrize("agent_cls", [ModularAgent, JointAgent])
def test_fused_losses_and_gradients_equal_autograd(critic, moves, world, agent_cls):
    agent, obs, action, returns, mask = craft_batch(critic, seed=1 + int(moves), world=world, agent_cls=agent_cls)
    coefs = dict(scale=1.0 / len(obs), entropy_coef=0.05, critic_coef=0.7, moves=moves)
    want_losses, want = autograd(agent, obs, action, returns, mask, **coefs)
    losses, grads = agent.ac_gradients(obs, action, returns, mask, **coefs)
    # Both sides sum ~400 float32 terms in different orders (torch's order even varies with buffer alignment
    # between processes): the rounding bound is n * eps ~ 2.4e-5 of the sum, so 1e-5 failed now and then.
    for key in want_losses:
        assert losses[key] == pytest.approx(want_losses[key], rel=5e-5, abs=1e-5), key
    assert set(grads) == {p for p in agent.parameters()}
    for p, g in grads.items():
        dense = g.to_dense() if g.is_sparse else g
        scale = float(want[p].abs().max()) + 1e-12
        assert float((dense - want[p]).abs().max()) <= 2e-5 * scale, (agent.name, world, critic, moves, tuple(p.shape))
    policy = agent.policies if agent_cls is ModularAgent else agent.policy
    assert float(want[policy.w2].abs().max()) > 1e-4  # the comparison is not between zeros


def test_fused_first_layer_gradient_lists_exactly_the_rows_the_batch_read():
    agent, obs, action, returns, mask = craft_batch("state+task")
    _, grads = agent.ac_gradients(obs, action, returns, mask, scale=1.0, entropy_coef=0.0, critic_coef=1.0,
                                  moves=False)
    g = grads[agent.policies.w1]
    assert g.is_sparse and g.is_coalesced()
    f = agent.policies.feature_size
    read = set()
    for b in range(len(obs)):
        for k in range(int(obs.active_counts[b])):
            read.add(int(obs.symbol[b]) * f + int(obs.active_indices[b, k]))
    assert g._indices()[0].tolist() == sorted(read)


def test_forced_stop_rows_move_only_the_critic():
    agent, obs, action, returns, mask = craft_batch("state+task")
    none = torch.zeros_like(mask)
    losses, grads = agent.ac_gradients(obs, action, returns, none, scale=1.0, entropy_coef=0.1, critic_coef=1.0,
                                       moves=False)
    assert losses["actor"] == 0.0 and losses["entropy"] == 0.0 and losses["critic"] > 0
    for p in (agent.policies.b1, agent.policies.w2, agent.policies.b2):
        assert float(grads[p].abs().max()) == 0.0
    assert float(grads[agent.critic.bias].abs().max()) > 0


@pytest.mark.parametrize("agent", ["modular", "joint"])
def test_fused_learner_runs_are_deterministic_and_resume_exactly(toy, tmp_path, agent):  # noqa: F811
    kw = dict(learner="fused", lr=0.01, rmsprop_initial=0.0, agent=agent)
    full = Trainer(toy(**kw), tmp_path / "full")
    full.train()
    again = Trainer(toy(**kw), tmp_path / "again")
    again.train()
    rows = runs.read_metrics(tmp_path / "full")
    assert stable(runs.read_metrics(tmp_path / "again")) == stable(rows)
    assert_resume_equals_uninterrupted(toy(**kw), tmp_path / "part", full, rows)
    # the same run under autograd: the same first update to float32 rounding, then its own trajectory
    ref = Trainer(toy(lr=0.01, rmsprop_initial=0.0, agent=agent), tmp_path / "ref")
    ref._round(None)
    first = runs.read_metrics(tmp_path / "ref")[0]
    mine = rows[0]
    assert first["episodes"] == mine["episodes"]
    assert mine["losses"]["critic"] == pytest.approx(first["losses"]["critic"], rel=1e-3)


def test_fused_learner_refuses_what_it_cannot_compute(toy, tmp_path):  # noqa: F811
    with pytest.raises(ValueError, match="learner"):
        toy(learner="gpu").validate()
    with pytest.raises(ValueError, match="learner"):
        toy(learner="fused", update="ppo").validate()
    class Gaussian(torch.nn.Module):  # an agent without the kernel (the continuous ones)
        name, action_kind, policy_output = "gaussian", "continuous", GaussianStop(2)

        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(3))

    with pytest.raises(ValueError, match="--learner fused has no kernel for agent 'gaussian'"):
        Learner(Gaussian(), toy(learner="fused"))


def test_the_fused_kernel_refuses_a_critic_it_has_no_layout_for():
    from sketchrl.agents.ac_gradient import ac_gradients
    from sketchrl.agents.critic import Critic

    critic = Critic("mlp", num_tasks=2, feature_size=3)
    with pytest.raises(ValueError, match="no critic 'mlp'"):
        ac_gradients(None, critic, None, None, None, None, scale=1.0, entropy_coef=0.0, critic_coef=1.0, moves=False)
