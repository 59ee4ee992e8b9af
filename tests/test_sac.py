"""``--update sac``: the tanh-Gaussian head, the hybrid soft value, the learner and its run contract."""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pytest
import torch

from sketchrl.agents.policy import TanhGaussianStop
from sketchrl.training.config import TrainConfig
from sketchrl.training.sac import fold_forced_steps, hybrid_soft_value, polyak

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")


def test_tanh_gaussian_log_prob_matches_torch_distributions():
    head = TanhGaussianStop(3)
    gen = torch.Generator().manual_seed(0)
    mean, log_std = torch.randn(5, 3, generator=gen), torch.randn(5, 3, generator=gen) * 0.3 - 0.5
    logit = torch.randn(5, generator=gen)
    params = torch.cat([mean, log_std, logit.view(-1, 1)], dim=1)
    z = mean + log_std.exp() * torch.randn(5, 3, generator=gen)
    control = torch.tanh(z)
    ref = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean, log_std.exp()), [torch.distributions.TanhTransform()])
    for stop in (0.0, 1.0):
        action = torch.cat([control, torch.full((5, 1), stop)], dim=1)
        bern = torch.nn.functional.logsigmoid(logit if stop else -logit)
        expected = bern + (1 - stop) * ref.log_prob(control).sum(1)
        assert torch.allclose(head.log_prob(params, action), expected, atol=1e-4)


def test_tanh_gaussian_rsample_is_in_range_and_its_log_prob_is_the_heads():
    head = TanhGaussianStop(4)
    params = torch.cat([torch.full((1000, 4), 2.0), torch.zeros(1000, 4), torch.full((1000, 1), -1.0)], dim=1)
    params.requires_grad_(True)
    control, logp = head.rsample(params, torch.Generator().manual_seed(1))
    assert control.abs().max() < 1 and control.mean() > 0.8  # tanh(2 + noise): mostly near +1
    again = head.log_prob(params.detach(), torch.cat([control.detach(), torch.zeros(1000, 1)], dim=1))
    stay = torch.nn.functional.logsigmoid(torch.tensor(1.0))  # log P(no STOP) at logit -1
    assert torch.allclose(logp.detach() + stay, again, atol=2e-3)
    logp.sum().backward()  # reparameterised: gradients reach the parameters
    assert params.grad[:, :8].abs().sum() > 0
    sampled = head.sample(params.detach(), torch.Generator().manual_seed(2))
    assert sampled[:, :4].abs().max() < 1 and set(sampled[:, 4].tolist()) <= {0.0, 1.0}
    assert torch.equal(head.greedy(params.detach())[:, :4], torch.tanh(torch.full((1000, 4), 2.0)))


def test_hybrid_soft_value_known_answer():
    v = hybrid_soft_value(torch.tensor([0.0]), torch.tensor([1.0]), torch.tensor([3.0]), 0.1)
    # p = 1/2: (1 + 0.1 ln 2) / 2 + (3 + 0.1 ln 2) / 2
    assert v.item() == pytest.approx(2.0 + 0.1 * math.log(2), abs=1e-6)
    certain_stop = hybrid_soft_value(torch.tensor([30.0]), torch.tensor([1.0]), torch.tensor([3.0]), 0.1)
    assert certain_stop.item() == pytest.approx(1.0, abs=1e-5)


@pytest.mark.parametrize(("q_stop", "soft_control", "stop_alpha"), [(1.0, 3.0, 0.5), (2.0, 1.0, 0.5), (0.0, 0.0, 1.0)])
def test_the_stop_heads_optimum_is_the_soft_argmax(q_stop, soft_control, stop_alpha):
    """-V is minimised at logit (Q(STOP) - soft Q(u)) / alpha_s: zero gradient there, descent finds it."""
    best = (q_stop - soft_control) / stop_alpha
    at = torch.tensor([best], requires_grad=True)
    hybrid_soft_value(at, torch.tensor([q_stop]), torch.tensor([soft_control]), stop_alpha).sum().backward()
    assert abs(at.grad.item()) < 1e-5
    logit = torch.tensor([0.5], requires_grad=True)
    opt = torch.optim.SGD([logit], lr=1.0)
    for _ in range(3000):
        opt.zero_grad()
        (-hybrid_soft_value(logit, torch.tensor([q_stop]), torch.tensor([soft_control]), stop_alpha)).sum().backward()
        opt.step()
    assert logit.item() == pytest.approx(best, abs=1e-2)


def test_a_forced_stop_is_folded_into_the_chosen_step_before_it():
    # episode A: rows 0-2, row 2 a forced final STOP; episode B: rows 3-6, row 4 a forced STOP mid-episode
    lengths = np.array([3, 4])
    reward = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], np.float32)
    forced = np.array([False, False, True, False, True, False, False])
    rows, nxt, r, discount, terminal = fold_forced_steps(lengths, reward, forced, 0.5)
    assert rows.tolist() == [0, 1, 3, 5, 6]
    assert nxt.tolist() == [1, 2, 5, 6, 6]
    assert r.tolist() == [1.0, 2.0 + 0.5 * 3.0, 4.0 + 0.5 * 5.0, 6.0, 7.0]
    assert discount.tolist() == [0.5, 0.25, 0.25, 0.5, 0.5]
    assert terminal.tolist() == [False, True, False, False, True]


def test_polyak_moves_the_target_by_tau():
    online, target = torch.nn.Linear(2, 1), torch.nn.Linear(2, 1)
    with torch.no_grad():
        online.weight.fill_(1.0)
        target.weight.fill_(0.0)
    polyak(target, online, 0.25)
    assert torch.allclose(target.weight, torch.full((1, 2), 0.25))


def test_sac_needs_a_continuous_world_and_the_stream_sampler(tmp_path):
    from sketchrl.training.trainer import Trainer
    cfg = dataclasses.replace(TrainConfig(), world="craft", update="sac", num_envs=4, tensorboard=False, progress=False)
    with pytest.raises(ValueError, match="sac is for continuous worlds"):
        Trainer(cfg, tmp_path / "run")
    with pytest.raises(ValueError, match="--sampler.*sac"):
        dataclasses.replace(TrainConfig(), world="cliff", update="sac", sampler="episodes").validate()
    with pytest.raises(ValueError, match="--sac-utd"):
        dataclasses.replace(TrainConfig(), world="cliff", update="sac", sac_utd=0.0).validate()


def tiny(**kw) -> TrainConfig:
    settings = dict(world="cliff", tasks=["path 0", "path 7"], update="sac", num_envs=4,
                    batch_transitions=120, updates_per_round=2, episodes=12, max_steps=40, max_subtask_steps=20,
                    hidden=16, threads=1, tensorboard=False, progress=False, curriculum="none", gamma=0.99,
                    sac_start=100, sac_batch=32, sac_utd=0.1)
    return dataclasses.replace(TrainConfig(), **{**settings, **kw})


@pytest.mark.mujoco
def test_sac_trains_the_subpolicies_and_stores_only_chosen_steps(tmp_path):
    from sketchrl.training.trainer import Trainer
    trainer = Trainer(tiny(), tmp_path / "run")
    learner = trainer.learner
    before = [p.detach().clone() for p in learner.actor_params]
    trainer.sampler.set_task_weights(["path 0", "path 7"], [0.5, 0.5])
    trainer.sampler.restart(0)
    batch = trainer.sampler.sample(trainer.agent, 120)
    stored = learner.store(batch)
    assert stored == int(batch.actor_mask.sum()) < batch.num_transitions  # a forced STOP (cap 20) is folded in
    assert learner.replay.cols["terminal"][:stored].sum() == batch.num_episodes  # one terminal per episode
    assert set(learner.replay.cols["discount"][:stored].tolist()) == {np.float32(0.99), np.float32(0.99 ** 2)}
    learner.replay = type(learner.replay)(learner.replay.capacity)
    rows = trainer.train()
    assert rows[-1]["episodes"] >= 12 and learner.steps > 0
    assert (tmp_path / "run" / "checkpoint.pt").exists()
    assert any(not b.equal(a.detach()) for b, a in zip(before, learner.actor_params, strict=True))


@pytest.mark.mujoco
def test_resumed_sac_run_matches_the_uninterrupted_one(tmp_path):
    from sketchrl.training.trainer import Trainer, resume
    whole = Trainer(tiny(obs_norm=True), tmp_path / "whole")
    whole.config.episodes = 24
    whole.train()
    part = Trainer(tiny(obs_norm=True), tmp_path / "part")
    part.train()
    resumed = resume(tmp_path / "part", {"episodes": 24})
    assert resumed.learner.steps == whole.learner.steps > 0
    for mine, theirs in ((whole.agent, resumed.agent), (whole.learner.q, resumed.learner.q),
                         (whole.learner.q_target, resumed.learner.q_target)):
        a, b = mine.state_dict(), theirs.state_dict()
        assert a.keys() == b.keys()
        for key in a:
            assert a[key].equal(b[key]), key
    assert whole.learner.alpha == resumed.learner.alpha


@pytest.mark.mujoco
def test_sac_learns_to_stop_where_stopping_pays(tmp_path):
    """Terminal one-step transitions: STOP pays 1 where feature 0 > 0, torques pay 0.5 everywhere.

    The critic learns both values and the STOP head turns towards STOP exactly where it pays more.
    """
    from sketchrl.training.trainer import Trainer
    trainer = Trainer(tiny(sac_batch=128, lr=3e-3), tmp_path / "run")
    learner, agent = trainer.learner, trainer.agent
    rng = np.random.default_rng(0)
    n, f = 4000, agent.info.feature_size
    features = np.zeros((n, f), np.float32)
    features[:, 0] = rng.choice([-1.0, 1.0], n)
    stop = (rng.random(n) < 0.5).astype(np.float32)
    reward = np.where(stop > 0, (features[:, 0] > 0).astype(np.float32), 0.5).astype(np.float32)
    learner.replay.add({"features": features, "next_features": features, "task": np.zeros(n, np.int64),
                        "symbol": np.zeros(n, np.int64), "next_symbol": np.zeros(n, np.int64),
                        "control": rng.uniform(-0.9, 0.9, (n, learner.num_controls)).astype(np.float32),
                        "stop": stop, "reward": reward, "discount": np.full(n, 0.99, np.float32),
                        "terminal": np.ones(n, bool)})
    for _ in range(400):
        learner.gradient_step()
    probe = np.zeros((2, f), np.float32)
    probe[:, 0] = [1.0, -1.0]
    from sketchrl.agents.base import ObsBatch
    obs = ObsBatch(torch.zeros(2, dtype=torch.int64), torch.zeros(2, dtype=torch.int64), features=torch.from_numpy(probe))
    with torch.no_grad():
        p_stop = torch.sigmoid(agent.policy_output.split(agent.forward_policy(obs))[2])
        state = learner.q.state_input(agent.features(obs), obs.symbol, obs.task)
        q_stop = learner.q.min_q(state, learner.q.action_input(torch.zeros(2, learner.num_controls), torch.ones(2)))
    assert q_stop[0].item() == pytest.approx(1.0, abs=0.15) and q_stop[1].item() == pytest.approx(0.0, abs=0.15)
    assert p_stop[0] > 0.9 and p_stop[1] < 0.1
