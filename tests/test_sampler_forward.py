"""The sampler's numba forward + draw (agents/sampler_forward.py) against the torch path,
and the trainer's --sampler-forward / --overlap options (determinism, exact resume)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sketchrl.agents.base import SpecInfo
from sketchrl.agents.config import AgentConfig
from sketchrl.agents.joint import JointAgent
from sketchrl.agents.modular import ModularAgent
from sketchrl.agents.policy import sample_categorical
from sketchrl.agents.sampler_forward import fused_dense, fused_sparse
from sketchrl.env import make_sketch_env
from sketchrl.training import runs
from sketchrl.training.config import SETTINGS_PRESETS
from sketchrl.training.observations import ObsBuffer
from sketchrl.training.trainer import Trainer, resume
from training_toy import stable, toy_configs


def observed(world: str, agent_cls, n: int = 96, steps: int = 12, seed: int = 0, sparse: bool = True, **config):
    """An agent with perturbed weights (a non-uniform policy) and ``steps`` slots of real observations."""
    env = make_sketch_env(world, n)
    agent = agent_cls(SpecInfo.from_env(env), AgentConfig(seed=seed, **config))
    gen = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for p in agent.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * 0.05)
    buf = ObsBuffer(env, steps, sparse=sparse)
    env.reset(seed=np.arange(n) + 100 * seed)
    rng = np.random.default_rng(seed)
    for slot in range(steps):
        buf.write(env, slot)
        res = env.step(rng.integers(0, env.num_actions - 1, n))  # moves only: episodes run on
        done = res.terminated | res.truncated
        if done.any():
            env.restart(done)
    return agent, buf


def torch_draws(agent, obs, seed: int) -> tuple[np.ndarray, np.ndarray]:
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        logits = agent.forward_policy(obs)
        return sample_categorical(logits, gen).numpy(), torch.softmax(logits, 1).numpy()


def fast_draws(agent, obs, seed: int, fused: bool) -> np.ndarray:
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(len(obs), 1, generator=gen).numpy().reshape(-1)
    out = np.full(len(obs), -1, np.int64)
    agent.sampler_forward(fused=fused)(obs, u, out)
    return out


CASES = [("craft", ModularAgent), ("craft", JointAgent), ("maze", ModularAgent), ("maze", JointAgent)]


@pytest.mark.parametrize("world,agent_cls", CASES)
def test_exact_path_draws_the_torch_actions_bit_for_bit(world, agent_cls):
    agent, buf = observed(world, agent_cls)
    for slot in range(buf.slots):
        obs = buf.view(slot)
        want, _ = torch_draws(agent, obs, seed=slot)
        assert np.array_equal(fast_draws(agent, obs, slot, fused=False), want), (world, slot)


@pytest.mark.parametrize("world,agent_cls", CASES)
def test_fused_path_probabilities_within_1e5_and_the_same_draws(world, agent_cls):
    agent, buf = observed(world, agent_cls, seed=1)
    policy = agent.policies if agent_cls is ModularAgent else agent.policy
    w2t = np.ascontiguousarray(policy.w2.detach().numpy().reshape(policy.hidden, -1, policy.num_actions)
                               .transpose(1, 2, 0))
    npy = {k: getattr(policy, k).detach().numpy() for k in ("w1", "b1", "b2")}
    f = agent.info.feature_size
    draws = 0
    for slot in range(buf.slots):
        obs = buf.view(slot)
        want, probs = torch_draws(agent, obs, seed=slot)
        got = fast_draws(agent, obs, slot, fused=True)
        assert np.array_equal(got, want), (world, slot)
        draws += len(got)
        # the probabilities the fused kernel draws from
        n = len(obs)
        u = np.zeros(n, np.float32)
        out = np.zeros(n, np.int64)
        fprobs = np.zeros((n, policy.num_actions), np.float64)
        chosen = np.zeros(n, np.float32)
        sym = obs.symbol.numpy() if agent_cls is ModularAgent else np.zeros(n, np.int64)
        if agent_cls is ModularAgent:
            extra, extra_key = np.zeros((0, 1), np.float32), np.zeros(1, np.int64)
        else:
            extra = (policy.sketch_code @ policy.w1[f:]).detach().numpy()
            extra_key = obs.task.numpy()
        if obs.sparse:
            fused_sparse(obs.active_indices.numpy(), obs.active_values.numpy(), obs.active_counts.numpy(), sym, f,
                         npy["w1"], npy["b1"], sym, extra, extra_key, w2t, npy["b2"], sym, u, out, fprobs, chosen)
        else:
            fused_dense(obs.features.numpy(), sym, npy["w1"], npy["b1"], sym, extra, extra_key, w2t, npy["b2"],
                        sym, u, out, fprobs, chosen)
        np.testing.assert_allclose(fprobs, probs, atol=1e-5, rtol=0)
        # the drawn action's probability, as the off-policy correction reads it
        np.testing.assert_allclose(chosen, fprobs[np.arange(n), out], rtol=1e-6)
    assert draws >= 1000


@pytest.fixture
def toy(monkeypatch, tmp_path):
    return toy_configs(monkeypatch, tmp_path, episodes=900)


@pytest.mark.parametrize("agent", ["modular", "joint"])
def test_exact_and_torch_forwards_give_identical_runs(toy, tmp_path, agent):
    paper = {**SETTINGS_PRESETS["paper"], "agent": agent}
    assert paper["sampler_forward"] == "exact"
    a = Trainer(toy(**{**paper, "sampler_forward": "torch"}), tmp_path / "a")
    a.train()
    b = Trainer(toy(**paper), tmp_path / "b")
    b.train()
    assert stable(runs.read_metrics(tmp_path / "a")) == stable(runs.read_metrics(tmp_path / "b"))
    for p, q in zip(a.agent.parameters(), b.agent.parameters(), strict=True):
        assert torch.equal(p, q)


def assert_resume_equals_uninterrupted(config, run_dir, full, rows) -> None:
    """Two rounds, a stop, ``resume``: the same metrics rows and final weights as the uninterrupted ``full``."""
    part = Trainer(config, run_dir)
    part._round(None)
    part._round(None)
    part.logger.close()
    resumed = resume(run_dir)
    assert stable(runs.read_metrics(run_dir)) == stable(rows)
    for p, q in zip(full.agent.parameters(), resumed.agent.parameters(), strict=True):
        assert torch.equal(p, q)


def assert_deterministic_and_resumable(config, tmp_path):
    """Train ``config`` twice (the same rows) and once with a stop and ``resume`` (the same rows and
    weights); returns the full run's trainer and its metrics rows."""
    full = Trainer(config, tmp_path / "full")
    full.train()
    rows = runs.read_metrics(tmp_path / "full")
    again = Trainer(config, tmp_path / "again")
    again.train()
    assert stable(runs.read_metrics(tmp_path / "again")) == stable(rows)
    assert_resume_equals_uninterrupted(config, tmp_path / "part", full, rows)
    return full, rows


def test_overlap_is_deterministic_one_update_stale_and_resumes_exactly(toy, tmp_path):
    # large steps from the start, so one update's staleness changes the draws
    kw = dict(sampler_forward="fused", overlap=True, lr=0.01, rmsprop_initial=0.0)
    full = Trainer(toy(**kw), tmp_path / "full")
    full.train()
    again = Trainer(toy(**kw), tmp_path / "again")
    again.train()
    assert stable(runs.read_metrics(tmp_path / "full")) == stable(runs.read_metrics(tmp_path / "again"))
    rows = runs.read_metrics(tmp_path / "full")
    assert all("overlap_wait" in r["timing"] for r in rows)
    # the first batch of a round is sampled before any update in both modes; later ones differ
    sync = Trainer(toy(**{**kw, "overlap": False}), tmp_path / "sync")
    sync.train()
    assert stable(runs.read_metrics(tmp_path / "sync")) != stable(rows)
    assert_resume_equals_uninterrupted(toy(**kw), tmp_path / "part", full, rows)


def test_the_overlap_sampler_thread_runs_numba_on_the_configured_threads(toy, tmp_path):
    import threading

    import numba

    t = Trainer(toy(overlap=True, threads=1, updates_per_round=4, episodes=10**6), tmp_path / "r")
    seen = []
    sample = t.sampler.sample

    def recording(*args, **kwargs):
        seen.append((threading.current_thread().name, numba.get_num_threads()))
        return sample(*args, **kwargs)

    t.sampler.sample = recording
    t._round(None)
    others = [n for name, n in seen if name.startswith("sampler")]
    assert others and set(others) == {1}  # numba's count is per thread: left alone it is the core count


def test_overlap_stops_at_the_episode_budget_without_a_pending_batch(toy, tmp_path):
    t = Trainer(toy(episodes=250, overlap=True, updates_per_round=50), tmp_path / "r")
    t.train()
    assert t._pending is None and t._pool is None
    assert t.episodes >= 250 and t.updates < 50


def test_unknown_sampler_forward_is_rejected(toy):
    with pytest.raises(ValueError, match="sampler-forward"):
        toy(sampler_forward="gpu").validate()
