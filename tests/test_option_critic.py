"""Option-critic: known-answer gradients on a tiny MDP, acting rules, learning, checkpoints and resume."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sketchrl.agents.base import ObsBatch, SpecInfo
from sketchrl.agents.config import AgentConfig, default_options
from sketchrl.agents.option_critic import FeatureLinear, OptionCriticAgent
from sketchrl.agents.policy import CategoricalStop
from sketchrl.agents.registry import agent_class
from sketchrl.agents.sparse import dense_to_sparse
from sketchrl.training.config import TrainConfig
from sketchrl.training.offpolicy import OptionCriticLearner, option_critic_losses
from sketchrl.training.trainer import Trainer
from training_toy import register

GAMMA, XI = 0.9, 0.01


def tiny_info(tasks: int = 1) -> SpecInfo:
    return SpecInfo(num_tasks=tasks, num_symbols=tasks, feature_size=2, num_actions=3,
                    sketch_table=np.arange(tasks, dtype=np.int32)[:, None], sketch_lengths=np.ones(tasks, np.int32),
                    task_names=tuple(f"t{i}" for i in range(tasks)), symbol_names=tuple(f"t{i}" for i in range(tasks)))


def tiny_agent() -> OptionCriticAgent:
    """K = 2 options over 2 one-hot states x0, x1; every value set by hand."""
    agent = OptionCriticAgent(tiny_info(), AgentConfig(options=2, oc_xi=XI))
    with torch.no_grad():
        # Q(x0) = [0.5, 0.2, 0.0], Q(x1) = [0.3, 0.6, 0.9] (options 0, 1, terminate)
        agent.q.weight.copy_(torch.tensor([[0.5, 0.2, 0.0], [0.3, 0.6, 0.9]]))
        agent.q.bias.zero_()
        # beta_0 = 0.5, beta_1 = 0.25 everywhere
        agent.beta.weight.zero_()
        agent.beta.bias.copy_(torch.tensor([[0.0, math.log(0.25 / 0.75)]]))
        # option 0: pi = [0.25, 0.75] over the two world actions (hidden layer unused: w2 = 0)
        agent.policies.w2.zero_()
        agent.policies.b2.copy_(torch.tensor([[0.0, math.log(3.0), 0.0], [0.0, 0.0, 0.0]]))
    return agent


def tiny_episode():
    """x0 (option 0 chosen, action 1) -> x1 (option 0 goes on, action 0) -> x1 (terminate, reward 1)."""
    feats = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    obs = ObsBatch(torch.zeros(3, dtype=torch.long), torch.zeros(3, dtype=torch.long), features=feats)
    return dict(obs=obs, action=torch.tensor([1, 0, 2]), reward=torch.tensor([0.0, 0.0, 1.0]),
                choice=torch.tensor([0, 0, 2]), prev=torch.tensor([-1, 0, 0]), nxt=torch.tensor([1, 2, 2]),
                terminal=torch.tensor([False, False, True]))


def test_intra_option_policy_gradient_known_answer():
    agent = tiny_agent()
    ep = tiny_episode()
    losses = option_critic_losses(agent, **ep, gamma=GAMMA, xi=XI, head=CategoricalStop())
    # U(0, x1) = (1 - 0.5) Q(x1, 0) + 0.5 max Q(x1) = 0.5 * 0.3 + 0.5 * 0.9 = 0.6; Q_U = 0.9 * 0.6 = 0.54
    adv0, adv1 = 0.54 - 0.5, 0.54 - 0.3
    assert float(losses["actor"].detach()) == pytest.approx(-(math.log(0.75) * adv0 + math.log(0.25) * adv1), abs=1e-6)
    h = -(0.25 * math.log(0.25) + 0.75 * math.log(0.75))
    assert float(losses["entropy"].detach()) == pytest.approx(2 * h, abs=1e-5)
    losses["actor"].backward()
    # d/d logits of -sum adv log pi(a): -adv (onehot(a) - pi), summed: row 0 (a=1) and row 1 (a=0)
    g = agent.policies.b2.grad[0]
    expect = [-adv0 * (0 - 0.25) - adv1 * (1 - 0.25), -adv0 * (1 - 0.75) - adv1 * (0 - 0.75), 0.0]
    assert g.tolist() == pytest.approx(expect, abs=1e-6)
    assert agent.policies.b2.grad[1].abs().sum() == 0  # option 1 never acted
    assert agent.q.weight.grad is None  # the critic is a constant in the policy gradient


def test_termination_gradient_known_answer():
    agent = tiny_agent()
    losses = option_critic_losses(agent, **tiny_episode(), gamma=GAMMA, xi=XI, head=CategoricalStop())
    # rows 1 and 2 carried option 0 into x1: beta_0(x1) (Q(x1, 0) - V(x1) + xi) each
    a = 0.3 - 0.9 + XI
    assert float(losses["termination"].detach()) == pytest.approx(2 * 0.5 * a, abs=1e-6)
    losses["termination"].backward()
    # d beta / d bias = beta (1 - beta) = 0.25; x1 is feature 1
    assert agent.beta.bias.grad[0].tolist() == pytest.approx([2 * 0.25 * a, 0.0], abs=1e-6)
    assert agent.beta.weight.grad[:, 0].tolist() == pytest.approx([0.0, 2 * 0.25 * a], abs=1e-6)
    # descending this gradient raises beta_0 at x1 (switching is better there: Q(x1, 0) < V(x1))
    assert agent.beta.bias.grad[0, 0] < 0


def test_q_loss_target_is_intra_option_q_learning():
    agent = tiny_agent()
    cfg = TrainConfig(world="craft", agent="option-critic", q_batch=3, options=2)
    learner = OptionCriticLearner(agent, cfg)
    cols = {"features": np.array([[1, 0], [0, 1], [0, 1]], np.float32),
            "next_features": np.array([[0, 1], [0, 1], [0, 1]], np.float32),
            "task": np.zeros(3, np.int64), "choice": np.array([0, 1, 2]), "reward": np.array([0, 0, 1], np.float32),
            "terminal": np.array([False, False, True])}
    loss = learner._q_loss(cols)
    # targets: 0.9 * U(0, x1) = 0.54; 0.9 * ((1 - .25) 0.6 + .25 * 0.9) = 0.6075; terminal: 1
    q = [0.5, 0.6, 0.9]
    expect = np.mean([(q[0] - 0.54) ** 2, (q[1] - 0.9 * (0.75 * 0.6 + 0.25 * 0.9)) ** 2, (q[2] - 1.0) ** 2])
    assert float(loss.detach()) == pytest.approx(expect, abs=1e-6)


def test_feature_linear_sparse_equals_dense():
    gen = torch.Generator().manual_seed(0)
    lin = FeatureLinear(3, 5, 4, bias=0.5, bound=0.3, generator=gen)
    feats = np.array([[0, 1, 0, 2, 0], [0, 0, 0, 0, 1], [1, 1, 1, 1, 1]], np.float32)
    group = torch.tensor([2, 0, 1])
    idx, val, cnt = dense_to_sparse(feats)
    dense = lin(ObsBatch(group, group, features=torch.from_numpy(feats)), group)
    sparse = lin(ObsBatch(group, group, active_indices=torch.from_numpy(idx), active_values=torch.from_numpy(val),
                          active_counts=torch.from_numpy(cnt)), group)
    assert torch.allclose(dense, sparse, atol=1e-6)


def test_acting_rules():
    agent = tiny_agent()
    n = 400
    agent.reset_memory(n)
    feats = torch.tensor([[1.0, 0.0]]).repeat(n, 1)
    obs = ObsBatch(torch.zeros(n, dtype=torch.long), torch.zeros(n, dtype=torch.long), features=feats)
    agent.epsilon.fill_(1.0)  # all random: terminate must still never be drawn at the first decision
    gen = torch.Generator().manual_seed(0)
    a = agent.act(obs, gen)
    assert (agent.record[:, 0] < 2).all() and (agent.record[:, 1] == -1).all() and (a < 2).all()
    first = agent.record[:, 0].copy()
    a = agent.act(obs, gen)  # now options run: prev is the option carried in; terminate is possible
    assert (agent.record[:, 1] == first).all()
    assert (agent.record[:, 0] == 2).any()
    assert ((a == 2) == (torch.from_numpy(agent.record[:, 0]) == 2)).all()  # terminate = the env's STOP
    mask = np.zeros(n, bool)
    mask[:10] = True
    agent.begin_episodes(mask)
    agent.act(obs, gen)
    assert (agent.record[:10, 1] == -1).all()
    # greedy: the best allowed choice, no termination below beta 0.5
    agent.reset_memory(1)
    agent.act(obs.select(torch.tensor([0])), gen, greedy=True)
    assert agent.record[0, 0] == 0  # Q(x0) = [0.5, 0.2, (terminate not allowed)]


def test_registry_and_default_option_counts():
    assert agent_class("option-critic", "discrete") is OptionCriticAgent
    with pytest.raises(ValueError, match="option-critic"):
        agent_class("option-critic", "continuous", world="cliff")
    assert default_options("craft") == 8 and default_options("maze") == 4
    assert TrainConfig(world="maze", agent="option-critic").agent_config().options == 4
    assert TrainConfig(world="craft", agent="option-critic").agent_config().options == 8


def test_termination_gradient_learns_to_terminate_where_switching_pays():
    """Option 0 should end at x1 (another choice is worth more there) and continue at x0."""
    agent = tiny_agent()
    agent.xi = 0.1  # the margin that favours continuing where the option is already the best choice
    with torch.no_grad():
        agent.beta.bias.zero_()
    opt = torch.optim.SGD([agent.beta.weight], lr=10.0)  # per-state terminations (one-hot states)
    feats = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    obs = ObsBatch(torch.zeros(2, dtype=torch.long), torch.zeros(2, dtype=torch.long), features=feats)
    ep = dict(obs=obs, action=torch.tensor([0, 0]), reward=torch.zeros(2), choice=torch.tensor([0, 0]),
              prev=torch.tensor([0, 0]), nxt=torch.tensor([1, 1]), terminal=torch.tensor([False, True]))
    for _ in range(100):
        opt.zero_grad()
        option_critic_losses(agent, **ep, gamma=GAMMA, xi=agent.xi, head=CategoricalStop())["termination"].backward()
        opt.step()
    beta = agent.termination(obs)[:, 0]
    # x0: Q(x0, 0) = 0.5 is the best choice there -> keep going; x1: Q(x1, 0) = 0.3 < 0.9 -> stop
    assert beta[0] < 0.1 and beta[1] > 0.9


def toy_config(world_file, episodes: int, **kw) -> TrainConfig:
    base = dict(world="corridor", world_file=str(world_file), agent="option-critic", seed=0, num_envs=16,
                batch_transitions=100, updates_per_round=4, episodes=episodes, curriculum="weight",
                progress=False, tensorboard=False, threads=1, q_batch=100, q_replay=1000, q_replay_good=100,
                q_sync=3, options=2)
    base.update(kw)
    return TrainConfig(**base)


def test_checkpoint_round_trip_and_resume_equals_uninterrupted(monkeypatch, tmp_path):
    world_file = register(monkeypatch, tmp_path)
    whole = Trainer(toy_config(world_file, 60), tmp_path / "whole")
    rows_whole = whole.train()
    assert len(rows_whole) >= 2 and whole.learner.q.steps > 0
    part = Trainer(toy_config(world_file, rows_whole[0]["episodes"]), tmp_path / "part")
    part.train()
    resumed = Trainer(toy_config(world_file, 60), tmp_path / "part", resume=True)
    assert resumed.learner.q.calls == part.learner.q.calls
    assert len(resumed.learner.q.replay) == len(part.learner.q.replay)
    rows_resumed = resumed.train()
    assert rows_resumed[-1]["task_reward"] == rows_whole[-1]["task_reward"]
    assert rows_resumed[-1]["losses"] == rows_whole[-1]["losses"]
    for a, b in zip(whole.agent.state_dict().values(), resumed.agent.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert torch.equal(whole.learner.q.target.weight, resumed.learner.q.target.weight)


def test_eval_and_render_drive_the_stateful_agent(monkeypatch, tmp_path):
    from sketchrl.training.evaluate import evaluate, load_run
    world_file = register(monkeypatch, tmp_path)
    Trainer(toy_config(world_file, 20), tmp_path / "run").train()
    loaded = load_run(tmp_path / "run")
    result = evaluate(loaded, episodes=30, num_envs=8)
    assert set(result["tasks"]) == {"left", "right", "left right", "right left"}
    assert all(v["episodes"] == 30 for v in result["tasks"].values())
    again = evaluate(loaded, episodes=30, num_envs=8)
    assert again == result
    greedy = evaluate(loaded, episodes=5, num_envs=5, greedy=True)
    assert 0 <= greedy["mean_success"] <= 1


@pytest.mark.slow
def test_option_critic_learns_the_corridor(monkeypatch, tmp_path):
    world_file = register(monkeypatch, tmp_path)
    trainer = Trainer(toy_config(world_file, 20_000, num_envs=32, batch_transitions=200, updates_per_round=10,
                                 q_batch=200, q_replay=5000, q_replay_good=500, q_sync=10), tmp_path / "oc")
    rows = trainer.train()
    first = rows[0]["mean_reward"]
    last = float(np.mean([r["mean_reward"] for r in rows[-5:]]))
    assert last > first + 0.15, (first, last)
