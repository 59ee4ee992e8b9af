"""Option-critic's termination remedies (docs/baselines-options.md): known answers and config checks.

``--oc-random-terminate false`` (epsilon's random draw never ends the episode),
``--oc-baseline epsilon`` (V of the termination advantage as the epsilon-greedy
expectation), ``--oc-deliberation-cost`` (Harb et al. 2018) and ``--oc-double-q``.
The tiny agent and episode are those of tests/test_option_critic.py.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from sketchrl.agents.base import ObsBatch
from sketchrl.agents.config import AgentConfig
from sketchrl.agents.option_critic import OptionCriticAgent
from sketchrl.agents.policy import CategoricalStop
from sketchrl.agents.stateful import epsilon_greedy, epsilon_greedy_expectation
from sketchrl.cli import main
from sketchrl.training.config import TrainConfig
from sketchrl.training.offpolicy import OptionCriticLearner, option_critic_losses
from test_option_critic import GAMMA, XI, tiny_agent, tiny_episode, tiny_info

Q = torch.tensor([[0.5, 0.2, 0.0], [0.3, 0.6, 0.9]])


def _agent(**kw) -> OptionCriticAgent:
    """tiny_agent's hand-set values under an AgentConfig with ``kw``."""
    hand = tiny_agent()
    agent = OptionCriticAgent(tiny_info(), AgentConfig(options=2, oc_xi=XI, **kw))
    agent.load_state_dict(hand.state_dict())
    return agent


# --- the epsilon-greedy expectation -----------------------------------------------------------
def test_epsilon_greedy_expectation_known_answers():
    # every column: (1 - .2) max + .2 mean
    v = epsilon_greedy_expectation(Q, None, 0.2)
    assert v.tolist() == pytest.approx([0.8 * 0.5 + 0.2 * 0.7 / 3, 0.8 * 0.9 + 0.2 * 1.8 / 3], abs=1e-6)
    # random draw over the options only (column 2 out of the pool): the max still spans it
    pool = torch.tensor([[True, True, False]] * 2)
    v = epsilon_greedy_expectation(Q, None, 0.2, pool)
    assert v.tolist() == pytest.approx([0.8 * 0.5 + 0.2 * 0.35, 0.8 * 0.9 + 0.2 * 0.45], abs=1e-6)
    # allowed narrows both: row 1 without column 2 -> max 0.6, mean 0.45
    allowed = torch.tensor([[True, True, True], [True, True, False]])
    v = epsilon_greedy_expectation(Q, allowed, 0.5)
    assert v.tolist() == pytest.approx([0.5 * 0.5 + 0.5 * 0.7 / 3, 0.5 * 0.6 + 0.5 * 0.45], abs=1e-6)
    # epsilon 0 is the max, epsilon 1 the mean
    assert epsilon_greedy_expectation(Q, None, 0.0).tolist() == pytest.approx([0.5, 0.9])
    assert epsilon_greedy_expectation(Q, None, 1.0).tolist() == pytest.approx([0.7 / 3, 0.6])


def test_epsilon_greedy_expectation_matches_the_draws():
    gen = torch.Generator().manual_seed(3)
    n = 200_000
    values = Q[1:].repeat(n, 1)
    pool = torch.tensor([[True, True, False]]).repeat(n, 1)
    picks = epsilon_greedy(values, None, 0.3, gen, pool)
    empirical = values.gather(1, picks.view(-1, 1)).mean()
    assert float(empirical) == pytest.approx(float(epsilon_greedy_expectation(Q[1:], None, 0.3, pool)[0]), abs=3e-3)


# --- the masked random draw ---------------------------------------------------------------------
def test_masked_random_draw_never_returns_the_excluded_column():
    gen = torch.Generator().manual_seed(0)
    n = 5000
    values = torch.zeros(n, 3)
    values[:, 2] = 1.0  # column 2 is the greedy pick
    pool = torch.tensor([[True, True, False]]).repeat(n, 1)
    random = epsilon_greedy(values, None, 1.0, gen, pool)
    assert (random != 2).all() and (random == 0).any() and (random == 1).any()
    assert (epsilon_greedy(values, None, 0.0, gen, pool) == 2).all()  # greedy still picks it
    # the same two uniforms per row whatever the pool: the stream position is unchanged
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    epsilon_greedy(values, None, 0.5, g1, pool)
    epsilon_greedy(values, None, 0.5, g2)
    assert torch.equal(g1.get_state(), g2.get_state())
    # a row whose pool is empty within allowed draws from allowed
    only = torch.tensor([[False, False, True]])
    assert int(epsilon_greedy(torch.zeros(1, 3), only, 1.0, gen, torch.tensor([[True, True, False]]))[0]) == 2


def test_default_random_draw_is_unchanged():
    values = torch.rand(300, 4, generator=torch.Generator().manual_seed(1))
    allowed = torch.rand(300, 4, generator=torch.Generator().manual_seed(2)) > 0.3
    allowed[:, 0] = True
    a = epsilon_greedy(values, allowed, 0.4, torch.Generator().manual_seed(7))
    b = epsilon_greedy(values, allowed, 0.4, torch.Generator().manual_seed(7), None)
    assert torch.equal(a, b)


def test_agent_random_choice_never_terminates_but_greedy_may():
    n = 2000
    feats = torch.tensor([[0.0, 1.0]]).repeat(n, 1)  # x1: terminate (0.9) is the best choice
    obs = ObsBatch(torch.zeros(n, dtype=torch.long), torch.zeros(n, dtype=torch.long), features=feats)
    for random_terminate, expect_random_terminates in ((True, True), (False, False)):
        agent = _agent(oc_random_terminate=random_terminate)
        with torch.no_grad():
            agent.q.weight[1, 2] = -1.0  # terminate worst: the greedy choice never takes it
            agent.beta.bias.fill_(10.0)  # options end every step: a fresh choice each step
        agent.reset_memory(n)
        agent.epsilon.fill_(1.0)
        gen = torch.Generator().manual_seed(0)
        agent.act(obs, gen)
        for _ in range(3):
            agent.act(obs, gen)
            assert bool((agent.record[:, 0] == 2).any()) is expect_random_terminates
    # greedy choice: terminate is still open with the flag off
    agent = _agent(oc_random_terminate=False)
    agent.reset_memory(1)
    with torch.no_grad():
        agent.beta.bias.fill_(10.0)
    agent.epsilon.fill_(0.0)
    gen = torch.Generator().manual_seed(0)
    one = obs.select(torch.tensor([0]))
    agent.act(one, gen)
    agent.act(one, gen)
    assert agent.record[0, 0] == 2


# --- the termination baseline --------------------------------------------------------------------
@pytest.mark.parametrize("random_terminate, v1", [(True, 0.8 * 0.9 + 0.2 * 0.6), (False, 0.8 * 0.9 + 0.2 * 0.45)])
def test_termination_gradient_with_the_epsilon_baseline(random_terminate, v1):
    agent = _agent(oc_baseline="epsilon", oc_random_terminate=random_terminate)
    agent.epsilon.fill_(0.2)
    losses = option_critic_losses(agent, **tiny_episode(), gamma=GAMMA, xi=XI, head=CategoricalStop())
    # rows 1 and 2 carried option 0 into x1: beta_0(x1) = 0.5, advantage Q(x1, 0) - V_eps(x1) + xi
    a = 0.3 - v1 + XI
    assert float(losses["termination"].detach()) == pytest.approx(2 * 0.5 * a, abs=1e-6)
    losses["termination"].backward()
    assert agent.beta.bias.grad[0].tolist() == pytest.approx([2 * 0.25 * a, 0.0], abs=1e-6)
    # the baseline touches the termination gradient only: the policy gradient is the max-based one
    base = option_critic_losses(_agent(), **tiny_episode(), gamma=GAMMA, xi=XI, head=CategoricalStop())
    assert float(losses["actor"].detach()) == pytest.approx(float(base["actor"].detach()), abs=1e-7)


def test_the_greedy_option_gets_a_positive_advantage_under_the_epsilon_baseline():
    agent = _agent(oc_baseline="epsilon")
    agent.epsilon.fill_(0.2)
    v = agent.switch_value(Q)
    assert float(Q[0, 0] - v[0]) == pytest.approx(0.2 * (0.5 - 0.7 / 3), abs=1e-6) and float(Q[0, 0] - v[0]) > 0
    assert torch.equal(_agent().switch_value(Q), Q.max(1).values)


# --- the deliberation cost ------------------------------------------------------------------------
ETA = 0.1


def test_deliberation_cost_in_the_policy_gradient_and_termination_known_answers():
    agent = _agent(oc_deliberation_cost=ETA)
    losses = option_critic_losses(agent, **tiny_episode(), gamma=GAMMA, xi=XI, head=CategoricalStop(),
                                  deliberation_cost=agent.deliberation_cost)
    # U(0, x1) = 0.5 * 0.3 + 0.5 * (0.9 - eta) = 0.55; Q_U = 0.9 * 0.55 = 0.495
    adv0, adv1 = 0.495 - 0.5, 0.495 - 0.3
    assert float(losses["actor"].detach()) == pytest.approx(-(math.log(0.75) * adv0 + math.log(0.25) * adv1), abs=1e-6)
    # termination advantage Q(x1, 0) - max Q(x1) + xi + eta
    assert float(losses["termination"].detach()) == pytest.approx(2 * 0.5 * (0.3 - 0.9 + XI + ETA), abs=1e-6)


def _q_cols():
    return {"features": np.array([[1, 0], [0, 1], [0, 1]], np.float32),
            "next_features": np.array([[0, 1], [0, 1], [0, 1]], np.float32),
            "task": np.zeros(3, np.int64), "choice": np.array([0, 1, 2]), "reward": np.array([0, 0, 1], np.float32),
            "terminal": np.array([False, False, True])}


def test_deliberation_cost_in_the_q_target():
    agent = _agent(oc_deliberation_cost=ETA)
    learner = OptionCriticLearner(agent, TrainConfig(world="craft", agent="option-critic", q_batch=3, options=2))
    loss = learner._q_loss(_q_cols())
    # 0.9 (0.5 * 0.3 + 0.5 * (0.9 - eta)) = 0.495; 0.9 (0.75 * 0.6 + 0.25 * (0.9 - eta)) = 0.585; terminal: 1
    q = [0.5, 0.6, 0.9]
    expect = np.mean([(q[0] - 0.495) ** 2, (q[1] - 0.585) ** 2, (q[2] - 1.0) ** 2])
    assert float(loss.detach()) == pytest.approx(expect, abs=1e-6)


# --- double Q -------------------------------------------------------------------------------------
@pytest.mark.parametrize("double, switch", [(False, 0.7), (True, 0.1)])
def test_double_q_target_evaluates_the_online_choice_with_the_target(double, switch):
    agent = _agent()
    cfg = TrainConfig(world="craft", agent="option-critic", q_batch=3, options=2, oc_double_q=double)
    learner = OptionCriticLearner(agent, cfg)
    with torch.no_grad():  # target Q(x1) = [0.4, 0.7, 0.1]; the online Q(x1) = [0.3, 0.6, 0.9] picks terminate
        learner.q.target.weight.copy_(torch.tensor([[0.5, 0.2, 0.0], [0.4, 0.7, 0.1]]))
    loss = learner._q_loss(_q_cols())
    t0 = 0.9 * (0.5 * 0.4 + 0.5 * switch)
    t1 = 0.9 * (0.75 * 0.7 + 0.25 * switch)
    expect = np.mean([(0.5 - t0) ** 2, (0.6 - t1) ** 2, (0.9 - 1.0) ** 2])
    assert float(loss.detach()) == pytest.approx(expect, abs=1e-6)


# --- configuration --------------------------------------------------------------------------------
def test_defaults_are_the_faithful_option_critic():
    cfg = TrainConfig(world="craft", agent="option-critic").validate()
    ac = cfg.agent_config()
    assert (cfg.oc_random_terminate, cfg.oc_baseline, cfg.oc_deliberation_cost, cfg.oc_double_q) == \
        (True, "max", 0.0, False)
    assert (ac.oc_random_terminate, ac.oc_baseline, ac.oc_deliberation_cost) == (True, "max", 0.0)
    on = TrainConfig(world="craft", agent="option-critic", oc_random_terminate=False, oc_baseline="epsilon",
                     oc_deliberation_cost=0.02).validate().agent_config()
    agent = OptionCriticAgent(tiny_info(), dataclasses.replace(on, options=2))
    assert (agent.random_terminate, agent.baseline, agent.deliberation_cost) == (False, "epsilon", 0.02)


@pytest.mark.parametrize("kw, message", [
    ({"oc_baseline": "mean"}, "--oc-baseline must be one of max, epsilon"),
    ({"oc_deliberation_cost": -0.01}, "--oc-deliberation-cost must be >= 0"),
    ({"oc_random_terminate": "no"}, "--oc-random-terminate must be true or false"),
    ({"oc_double_q": 1}, "--oc-double-q must be true or false"),
])
def test_bad_values_are_refused_clearly(kw, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(world="craft", agent="option-critic", **kw).validate()


def test_agent_config_refuses_bad_values():
    with pytest.raises(ValueError, match="unknown oc_baseline 'mean'"):
        AgentConfig(oc_baseline="mean")
    with pytest.raises(ValueError, match="oc_deliberation_cost must be >= 0"):
        AgentConfig(oc_deliberation_cost=-1.0)


@pytest.mark.parametrize("args, message", [
    (["--oc-baseline", "mean"], "invalid choice: 'mean'"),
    (["--oc-random-terminate", "maybe"], "--oc-random-terminate"),
    (["--oc-deliberation-cost", "-0.5"], "--oc-deliberation-cost must be >= 0"),
])
def test_cli_refuses_bad_values(args, message, tmp_path, capsys):
    try:
        code = main(["train", "--world", "craft", "--agent", "option-critic", "--episodes", "10",
                     "--out", str(tmp_path / "bad"), *args])
    except SystemExit as e:  # argparse's own refusals
        code = e.code
    assert code == 2
    assert message in capsys.readouterr().err
