"""``--off-policy-correction truncated-is``: the actor term weighted by min(1, pi/mu).

Known answers for the weight (torch path and fused kernel), the sampler's record
of mu (every forward path), and the trainer with it (determinism, exact resume,
refusals)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sketchrl.agents.joint import JointAgent
from sketchrl.agents.modular import ModularAgent
from sketchrl.agents.policy import CategoricalStop
from sketchrl.env import make_sketch_env
from sketchrl.training import runs
from sketchrl.training.learner import actor_critic_losses
from sketchrl.training.sampler import LockstepSampler
from sketchrl.training.trainer import Trainer
from test_ac_gradient import craft_batch
from test_sampler_forward import assert_deterministic_and_resumable, toy  # noqa: F401  (toy: the corridor fixture)
from training_toy import stable

COEFS = dict(entropy_coef=0.05, critic_coef=0.7, moves=False)


def current_probs(agent, obs, action) -> torch.Tensor:
    with torch.no_grad():
        return torch.softmax(agent.forward_policy(obs), 1).gather(1, action[:, None])[:, 0]


def test_the_weight_is_one_where_the_behaviour_was_the_current_policy_and_the_ratio_below():
    agent, obs, action, returns, mask = craft_batch("state+task", seed=3)
    head = CategoricalStop()
    logits = agent.forward_policy(obs).detach()
    values = agent.value(obs).detach()
    p = current_probs(agent, obs, action)
    plain, critic, entropy = actor_critic_losses(head, logits, values, action, returns, mask)
    same, critic_same, entropy_same = actor_critic_losses(head, logits, values, action, returns, mask,
                                                          behaviour_prob=p)
    assert float(same) == pytest.approx(float(plain), rel=1e-6)
    # mu = 2 pi: ratio 1/2 on every row halves the actor term; critic and entropy unchanged
    half, critic_half, entropy_half = actor_critic_losses(head, logits, values, action, returns, mask,
                                                          behaviour_prob=2 * p)
    assert float(half) == pytest.approx(0.5 * float(plain), rel=1e-5)
    assert float(critic_half) == float(critic) and float(entropy_half) == float(entropy)
    # mu = pi / 2: ratio 2, truncated at 1
    trunc, _, _ = actor_critic_losses(head, logits, values, action, returns, mask, behaviour_prob=p / 2)
    assert float(trunc) == pytest.approx(float(plain), rel=1e-6)


@pytest.mark.parametrize("agent_cls", [ModularAgent, JointAgent])
def test_the_fused_kernel_weights_the_actor_gradient_as_autograd_does(agent_cls):
    agent, obs, action, returns, mask = craft_batch("state+task", seed=4, agent_cls=agent_cls)
    n = len(obs)
    p = current_probs(agent, obs, action)
    rng = np.random.default_rng(0)
    mu = (p * torch.from_numpy(rng.uniform(0.5, 2.0, n).astype(np.float32))).clamp(max=1.0)
    scale = 1.0 / n
    # autograd with the correction
    agent.zero_grad(set_to_none=True)
    actor, critic, entropy = actor_critic_losses(CategoricalStop(), agent.forward_policy(obs), agent.value(obs),
                                                 action, returns, mask, behaviour_prob=mu)
    (scale * (actor - COEFS["entropy_coef"] * entropy + COEFS["critic_coef"] * critic)).backward()
    want = {q: (q.grad.to_dense() if q.grad.is_sparse else q.grad).clone() for q in agent.parameters()}
    losses, grads = agent.ac_gradients(obs, action, returns, mask, scale=scale, behaviour_prob=mu, **COEFS)
    _, plain = agent.ac_gradients(obs, action, returns, mask, scale=scale, **COEFS)
    assert losses["actor"] == pytest.approx(float(actor.detach()), rel=5e-5, abs=1e-5)
    policy = agent.policies if agent_cls is ModularAgent else agent.policy
    for q, g in grads.items():
        dense = g.to_dense() if g.is_sparse else g
        bound = 2e-5 * (float(want[q].abs().max()) + 1e-12)
        assert float((dense - want[q]).abs().max()) <= bound, tuple(q.shape)
    # the weights below 1 changed the policy's gradient (the comparison is not with the uncorrected one)
    assert float((grads[policy.w2] - plain[policy.w2]).abs().max()) > 1e-4


@pytest.mark.parametrize("forward", ["exact", "fused", "torch"])
def test_the_sampler_records_the_probability_the_sampling_policy_gave_each_action(forward):
    env = make_sketch_env("craft", 32)
    from sketchrl.agents.base import SpecInfo
    from sketchrl.agents.config import AgentConfig
    agent = ModularAgent(SpecInfo.from_env(env), AgentConfig(seed=0))
    with torch.no_grad():
        gen = torch.Generator().manual_seed(1)
        for q in agent.parameters():
            q.add_(torch.randn(q.shape, generator=gen) * 0.3)  # a peaked policy: probabilities far from uniform
    sampler = LockstepSampler(env, torch.Generator().manual_seed(2), 0.9, 200, forward=forward, record_behaviour=True)
    sampler.restart(seed=0)
    batch = sampler.sample(agent, 200)
    assert batch.behaviour_prob is not None and batch.behaviour_prob.shape == batch.action.shape
    want = current_probs(agent, batch.obs, batch.action)  # weights unchanged since sampling
    np.testing.assert_allclose(batch.behaviour_prob.numpy(), want.numpy(), rtol=2e-5)
    assert float(want.min()) < 0.5 * float(want.max())  # the check distinguishes actions


def test_without_the_option_the_sampler_records_nothing():
    env = make_sketch_env("craft", 8)
    from sketchrl.agents.base import SpecInfo
    from sketchrl.agents.config import AgentConfig
    agent = ModularAgent(SpecInfo.from_env(env), AgentConfig(seed=0))
    sampler = LockstepSampler(env, torch.Generator().manual_seed(2), 0.9, 50)
    sampler.restart(seed=0)
    assert sampler.sample(agent, 50).behaviour_prob is None


@pytest.mark.parametrize("learner", ["torch", "fused"])
@pytest.mark.parametrize("overlap", [False, True])
def test_corrected_runs_are_deterministic_resume_exactly_and_differ_from_uncorrected(toy, tmp_path, learner,  # noqa: F811
                                                                                   overlap):
    kw = dict(learner=learner, overlap=overlap, lr=0.01, rmsprop_initial=0.0, off_policy_correction="truncated-is")
    _, rows = assert_deterministic_and_resumable(toy(**kw), tmp_path)
    plain = Trainer(toy(**{**kw, "off_policy_correction": "none"}), tmp_path / "plain")
    plain.train()
    # carried-over episodes (and --overlap) sample from older weights: some weights are < 1
    assert stable(runs.read_metrics(tmp_path / "plain")) != stable(rows)


def test_the_option_refuses_samplers_and_rules_it_cannot_correct(toy):  # noqa: F811
    with pytest.raises(ValueError, match="off-policy-correction"):
        toy(off_policy_correction="v-trace").validate()
    for bad in (dict(sampler="episodes"), dict(update="ppo"), dict(ray="local")):
        with pytest.raises(ValueError, match="off-policy-correction"):
            toy(off_policy_correction="truncated-is", **bad).validate()
