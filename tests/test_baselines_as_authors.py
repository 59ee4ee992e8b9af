"""The options that run the baselines as the authors did: forced stop, episodic sampler, uniform reset, lengths."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sketchrl.agents.base import Agent
from sketchrl.agents.policy import CategoricalStop
from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from sketchrl.training.curriculum import Curriculum
from sketchrl.training.episode_sampler import EpisodeSampler, last_step_first
from sketchrl.training.sampler import LockstepSampler
from sketchrl.training.trainer import Trainer, build_agent_for, build_env, resume
from training_toy import stable, toy_configs


@pytest.fixture
def toy(monkeypatch, tmp_path):
    return toy_configs(monkeypatch, tmp_path)


def walk_left(env, steps):
    """Step every copy with 'left' (never STOP); per step the (forced, terminated, truncated, reward) of copy 0."""
    out = []
    for _ in range(steps):
        res = env.step(np.zeros(env.num_envs, np.int64))
        out.append((bool(res.forced[0]), bool(res.terminated[0]), bool(res.truncated[0]), float(res.reward[0])))
    return out


@pytest.mark.parametrize(("mode", "first_forced"), [("after-cap", 6), ("authors", 5)])
def test_forced_stop_falls_on_the_cap_th_step_with_the_authors_option(toy, mode, first_forced):
    env = build_env(toy(max_subtask_steps=5, forced_stop=mode, tasks=["left right"]), 1, tasks=["left right"])
    env.reset(seed=0)
    steps = walk_left(env, 12)
    forced = [i + 1 for i, s in enumerate(steps) if s[0]]
    # authors: 4 actions, then the 5th step is the forced STOP (their logs: 14 actions + STOP at cap 15)
    assert forced[0] == first_forced
    assert forced[1] == 2 * first_forced  # the second subtask gets the same allowance


def test_authors_forced_stop_at_the_episode_cap_pays_the_goal_reward(toy):
    # the independent agent's case: subtask cap = episode cap = 10; walking left reaches the 'left' goal
    after = build_env(toy(max_steps=10, max_subtask_steps=10, agent="independent", tasks=["left"]), 1, tasks=["left"])
    after.max_subtask_steps = 10  # the independent agent asks for 100; use the test's cap
    after.reset(seed=0)
    last = walk_left(after, 10)[-1]
    assert last == (False, False, True, 0.0)  # truncated at step 10 before any forced STOP: no reward

    cfg = toy(max_steps=10, max_subtask_steps=10, forced_stop="authors", tasks=["left"])
    authors = build_env(cfg, 1, tasks=["left"])
    authors.reset(seed=0)
    steps = walk_left(authors, 10)
    assert steps[-1] == (True, True, False, 1.0)  # the 10th step is the forced final STOP, and it pays
    assert not any(s[1] or s[2] for s in steps[:-1])


def test_independent_curriculum_uses_the_collapsed_lengths(toy, tmp_path):
    t = Trainer(toy(agent="independent"), tmp_path / "ind")
    idx, w = t.curriculum.weights()
    assert t.curriculum.l_max == 1 == t.curriculum.longest
    assert sorted(idx.tolist()) == [0, 1, 2, 3]  # every task, the two-step ones included
    np.testing.assert_allclose(w, 1.0)
    m = Trainer(toy(), tmp_path / "mod")  # the modular agent keeps the sketches' own lengths
    assert sorted(m.curriculum.weights()[0].tolist()) == [0, 1]


def test_uniform_weights_in_the_first_round_after_l_max_grows():
    def run(uniform):
        c = Curriculum("length+weight", [1, 1, 2], uniform_on_advance=uniform)
        c.end_round(np.array([0.5, 0.5, np.nan]))
        first = c.weights()[1].tolist()  # l_max stays 1: weighted
        c.end_round(np.array([0.9, 0.85, np.nan]))  # l_max grows to 2
        grown = c.weights()[1].tolist()
        c.end_round(np.array([0.9, 0.85, 0.2]))
        return first, grown, c.weights()[1].tolist()

    first, grown, after = run(uniform=False)
    np.testing.assert_allclose(first, [0.51, 0.51])
    np.testing.assert_allclose(grown, [0.11, 0.16, 1.01])  # the new task takes most of the round
    first, grown_u, after_u = run(uniform=True)
    np.testing.assert_allclose(grown_u, [1.0, 1.0, 1.0])  # the authors': uniform over the new task set
    np.testing.assert_allclose(after_u, after)  # and weighted again from the next round
    c = Curriculum("length+weight", [1, 2], uniform_on_advance=True)
    c.end_round(np.array([0.9, np.nan]))
    d = Curriculum("length+weight", [1, 2], uniform_on_advance=True)
    d.load_state_dict(c.state_dict())
    assert d.weights()[1].tolist() == c.weights()[1].tolist() == [1.0, 1.0]


class VersionAgent(Agent):
    """Always the action ``version`` (a huge logit on it), so a batch shows which policy made each step."""

    name = "version"

    def __init__(self, info, config):
        super().__init__(info, config)
        self.policy_output = CategoricalStop()
        self.version = 0

    def forward_policy(self, obs):
        logits = torch.full((len(obs), self.info.num_actions), -1e9)
        logits[:, self.version] = 0.0
        return logits

    def value(self, obs):
        return torch.zeros(len(obs))


def test_episode_sampler_batch_sizes_counts_and_returns(toy):
    cfg = toy(max_subtask_steps=4, forced_stop="authors", num_envs=8)
    env = build_env(cfg, 8)
    agent = build_agent_for(cfg, env)
    s = EpisodeSampler(env, torch.Generator().manual_seed(0), 0.9, 50)
    s.restart(0)
    batch = s.sample(agent, 50)
    assert batch.num_transitions == 50  # exactly D
    assert bool(batch.actor_mask.all())  # forced STOPs are not in the batch
    assert batch.num_episodes % 8 == 0  # whole rollouts of 8 fresh episodes are counted
    assert batch.episode_length.sum() >= 50
    assert len(batch.obs) == 50 and batch.returns.shape == (50,) and batch.reward.shape == (50,)
    # returns are 0.9^k * the final reward within an episode (reward only at the end): never above 1
    assert float(batch.returns.max()) <= 1.0


def test_last_step_first_reverses_each_segment():
    assert last_step_first(np.array([3, 2])).tolist() == [2, 1, 0, 4, 3]
    assert last_step_first(np.array([1, 0, 2])).tolist() == [0, 2, 1]
    assert last_step_first(np.array([], np.int64)).tolist() == []


def test_episode_sampler_cut_episode_keeps_its_last_steps(toy):
    """As the authors' batch: episodes in order, each last step first, so the episode the cut falls in
    contributes its final steps (the largest returns), not its first."""
    cfg = toy(max_subtask_steps=10, forced_stop="authors", num_envs=4, tasks=["left"])
    env = build_env(cfg, 4, tasks=["left"])
    agent = VersionAgent(build_agent_for(cfg, env).info, build_agent_for(cfg, env).config)  # always 'left'
    full = EpisodeSampler(env, torch.Generator().manual_seed(0), 0.9, 10_000)
    full.restart(0)
    whole = full.sample(agent, 1)
    lengths = whole.episode_length
    assert (lengths == lengths[0]).all()  # every episode: 9 lefts (the start is 2..8 cells out) and the forced STOP
    chosen = int(lengths[0]) - 1
    cut = EpisodeSampler(env, torch.Generator().manual_seed(0), 0.9, 10_000)
    cut.restart(0)
    batch = cut.sample(agent, chosen + 2)
    first, tail = batch.returns[:chosen], batch.returns[chosen:]
    assert float(first.max()) > 0  # walking left reaches the goal: the forced final STOP pays
    # the first episode whole, last step first (returns falling), then the second episode's last two steps
    np.testing.assert_allclose(first.numpy(), 0.9 ** np.arange(1, chosen + 1), rtol=1e-6)
    np.testing.assert_allclose(tail.numpy(), [0.9, 0.81], rtol=1e-6)


def test_episode_sampler_records_which_episodes_completed(toy):
    cfg = toy(max_subtask_steps=4, forced_stop="authors", num_envs=8)
    env = build_env(cfg, 8)
    s = EpisodeSampler(env, torch.Generator().manual_seed(0), 0.9, 400)
    s.restart(0)
    batch = s.sample(build_agent_for(cfg, env), 400)
    assert batch.episode_completed is not None and batch.episode_completed.shape == batch.episode_task.shape
    # the toy pays 1 exactly for a final STOP with the goal met: completed <=> paid
    assert 0 < int(batch.episode_completed.sum()) < batch.num_episodes
    assert np.array_equal(batch.episode_completed, batch.episode_reward > 0)


def test_episode_sampler_uses_only_the_current_policy_and_the_stream_sampler_lags(toy):
    from sketchrl.agents.base import SpecInfo
    from sketchrl.agents.config import AgentConfig

    cfg = toy(num_envs=8, max_steps=30)
    env = build_env(cfg, 8)
    agent = VersionAgent(SpecInfo.from_env(env), AgentConfig(hidden=4))
    episodic = EpisodeSampler(env, torch.Generator().manual_seed(0), 0.9, 40)
    episodic.restart(0)
    for version in (0, 1, 0, 1):  # 'left' then 'right' policies; never STOP, so episodes run to the cap
        agent.version = version
        batch = episodic.sample(agent, 40)
        assert set(batch.action.tolist()) == {version}

    env2 = build_env(cfg, 8)
    stream = LockstepSampler(env2, torch.Generator().manual_seed(0), 0.9, 40)
    stream.restart(0)
    agent.version = 0
    stream.sample(agent, 40)
    agent.version = 1
    mixed = stream.sample(agent, 40)
    assert set(mixed.action.tolist()) == {0, 1}  # episodes begun under the old policy finish in this batch


def test_episode_sampler_resume_equals_uninterrupted(toy, tmp_path):
    kw = dict(episodes=1500, sampler="episodes", forced_stop="authors", advance_weights="uniform",
              max_subtask_steps=6, updates_per_round=4)
    full = Trainer(toy(**kw), tmp_path / "full")
    full.train()
    part = Trainer(toy(**kw), tmp_path / "part")
    part._round(None)
    part._round(None)
    part.logger.close()
    resumed = resume(tmp_path / "part")
    rows = runs.read_metrics(tmp_path / "full")
    assert len(rows) >= 4
    assert stable(runs.read_metrics(tmp_path / "part")) == stable(rows)
    for p, q in zip(full.agent.parameters(), resumed.agent.parameters(), strict=True):
        assert torch.equal(p, q)
    # every round counts whole rollouts of num_envs episodes
    assert all(r["episodes"] % 16 == 0 for r in rows)
    config = json.loads((tmp_path / "full" / runs.CONFIG).read_text())
    assert config["sampler"] == "episodes" and config["forced_stop"] == "authors"


def test_option_values_are_checked(toy):
    with pytest.raises(ValueError, match="--sampler"):
        TrainConfig(sampler="batched").validate()
    with pytest.raises(ValueError, match="--forced-stop"):
        TrainConfig(forced_stop="before").validate()
    with pytest.raises(ValueError, match="--advance-weights"):
        TrainConfig(advance_weights="reset").validate()
    with pytest.raises(ValueError, match="ppo"):
        TrainConfig(sampler="episodes", update="ppo").validate()
    with pytest.raises(ValueError, match="max-subtask-steps"):
        TrainConfig(forced_stop="authors", max_subtask_steps=1).validate()
