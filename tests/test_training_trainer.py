"""The trainer on the toy corridor world: determinism, exact resume, learning, run folder, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from sketchrl.training.runs import CheckpointError, load_checkpoint
from sketchrl.training.sampler import LockstepSampler
from sketchrl.training.trainer import Trainer, build_agent_for, build_env, resume
from training_toy import stable, toy_configs


@pytest.fixture
def toy(monkeypatch, tmp_path):
    return toy_configs(monkeypatch, tmp_path)


def test_metrics_rows_have_the_documented_keys_and_counts(toy, tmp_path):
    t = Trainer(toy(tensorboard=True), tmp_path / "run")
    t.train()
    rows = runs.read_metrics(tmp_path / "run")
    assert len(rows) >= 2 and rows[-1]["episodes"] >= 600
    keys = {"round", "updates", "episodes", "transitions", "wall_seconds", "episodes_per_second", "l_max",
            "task_reward", "mean_reward", "losses", "grad_norm"}
    assert keys <= set(rows[0])
    assert [r["round"] for r in rows] == list(range(1, len(rows) + 1))
    assert rows[0]["updates"] == 5 and rows[0]["transitions"] >= 5 * 200
    assert set(rows[0]["task_reward"]) == {"left", "right", "left right", "right left"}
    # round 1 draws only the length-1 tasks; undrawn tasks count 0 in the mean
    assert rows[0]["task_reward"]["left right"] is None and rows[0]["l_max"] == 1
    tr = rows[0]["task_reward"]
    assert rows[0]["mean_reward"] == pytest.approx((tr["left"] + tr["right"]) / 4)
    assert set(rows[0]["losses"]) == {"actor", "critic", "entropy"}
    assert json.loads((tmp_path / "run" / runs.CONFIG).read_text())["seed"] == 3
    assert any((tmp_path / "run" / "tb").iterdir())
    load_checkpoint(tmp_path / "run" / runs.CHECKPOINT)


def test_same_seed_gives_identical_metrics_and_weights(toy, tmp_path):
    a = Trainer(toy(), tmp_path / "a")
    a.train()
    b = Trainer(toy(), tmp_path / "b")
    b.train()
    assert stable(runs.read_metrics(tmp_path / "a")) == stable(runs.read_metrics(tmp_path / "b"))
    for p, q in zip(a.agent.parameters(), b.agent.parameters(), strict=True):
        assert torch.equal(p, q)
    c = Trainer(toy(seed=4), tmp_path / "c")
    c.train()
    assert stable(runs.read_metrics(tmp_path / "a")) != stable(runs.read_metrics(tmp_path / "c"))


def test_resume_equals_uninterrupted(toy, tmp_path):
    full = Trainer(toy(episodes=900), tmp_path / "full")
    full.train()
    part = Trainer(toy(episodes=900), tmp_path / "part")
    part._round(None)  # stop after two rounds, as if killed at a round boundary
    part._round(None)
    part.logger.close()
    # a crash after the metrics row of round 3 but before its checkpoint leaves an extra row
    with (tmp_path / "part" / runs.METRICS).open("a") as f:
        f.write(json.dumps({"round": 3, "stale": True}) + "\n")
    resumed = resume(tmp_path / "part")
    assert stable(runs.read_metrics(tmp_path / "part")) == stable(runs.read_metrics(tmp_path / "full"))
    for p, q in zip(full.agent.parameters(), resumed.agent.parameters(), strict=True):
        assert torch.equal(p, q)
    s_full = full.learner.optimizer.state_dict()["state"]
    s_res = resumed.learner.optimizer.state_dict()["state"]
    assert all(torch.equal(s_full[k]["square_avg"], s_res[k]["square_avg"]) for k in s_full)


def test_a_short_run_learns_well_above_chance(toy, tmp_path):
    # a random walk reaches the goal end in ~1/3 of the one-step episodes; learnt: ~all of them.
    # rmsprop_initial=0: the paper's warm-up (average starting at 1) spans more updates than this run has
    t = Trainer(toy(episodes=5000, num_envs=64, batch_transitions=500, updates_per_round=10, hidden=32,
                    lr=0.003, rmsprop_initial=0.0), tmp_path / "r")
    t.train()
    rows = runs.read_metrics(tmp_path / "r")
    first, last = rows[0]["task_reward"], rows[-1]
    assert (first["left"] + first["right"]) / 2 < 0.5
    assert last["l_max"] == 2  # the curriculum moved on to the two-step tasks
    assert last["mean_reward"] > 0.8, last


def test_sampler_batches_hold_whole_episodes_and_carry_running_ones_over(toy):
    cfg = toy()
    env = build_env(cfg, 8)
    agent = build_agent_for(cfg, env)
    s = LockstepSampler(env, torch.Generator().manual_seed(0), 0.9, 50, sparse=True)
    s.restart(0)
    batch = s.sample(agent, 50)
    assert batch.num_transitions >= 50
    assert batch.episode_length.sum() == batch.num_transitions
    # each episode's returns are 0.9 ** (steps to its end) * its final reward (reward only at the end)
    ret = batch.returns.numpy()
    ends = np.cumsum(batch.episode_length) - 1
    np.testing.assert_allclose(ret[ends], batch.episode_reward, rtol=1e-6)
    start = 0
    for length, end in zip(batch.episode_length, ends, strict=True):
        seg = ret[start:end + 1]
        np.testing.assert_allclose(seg, seg[-1] * 0.9 ** np.arange(length - 1, -1, -1), rtol=1e-5)
        start = end + 1
    # running episodes are kept: the next call's episodes started before it
    in_flight = s.ep_start.copy()
    batch2 = s.sample(agent, 50)
    assert batch2.num_transitions >= 50 and (in_flight < s.g).all()


def test_corrupt_or_truncated_checkpoint_gives_a_clear_error_and_is_left_alone(toy, tmp_path):
    t = Trainer(toy(episodes=200), tmp_path / "run")
    t.train()
    ck = tmp_path / "run" / runs.CHECKPOINT
    data = ck.read_bytes()
    ck.write_bytes(data[: len(data) // 2])
    metrics_before = (tmp_path / "run" / runs.METRICS).read_text()
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        resume(tmp_path / "run", {"episodes": 400})
    assert ck.read_bytes() == data[: len(data) // 2]
    assert (tmp_path / "run" / runs.METRICS).read_text() == metrics_before
    ck.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(ck)


def test_bad_config_values_and_existing_run_folder(toy, tmp_path):
    with pytest.raises(ValueError, match="--lr must be > 0, got -0.1"):
        toy(lr=-0.1).validate()
    with pytest.raises(ValueError, match="unknown agent 'foo'"):
        Trainer(toy(agent="foo"), tmp_path / "x")
    with pytest.raises(ValueError, match="unknown world 'nowhere'"):
        Trainer(toy(world="nowhere"), tmp_path / "y")
    with pytest.raises(ValueError, match="unknown config key.*'learning_rate'"):
        TrainConfig.from_dict({"learning_rate": 0.1})
    (tmp_path / "z").mkdir()
    (tmp_path / "z" / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not empty"):
        Trainer(toy(), tmp_path / "z")
    assert (tmp_path / "z" / "keep.txt").read_text() == "mine"


def test_checkpoint_from_an_older_optimiser_gives_a_clear_error_and_is_left_alone(toy, tmp_path):
    t = Trainer(toy(episodes=200), tmp_path / "run")
    t.train()
    ck = tmp_path / "run" / runs.CHECKPOINT
    state = load_checkpoint(ck)
    for param_state in state["optimizer"]["state"].values():
        del param_state["last_step"]  # what checkpoints from before the row-lazy RMSProp held
    torch.save(state, ck)
    data = ck.read_bytes()
    with pytest.raises(CheckpointError, match="does not match this sketchrl version.*last_step"):
        resume(tmp_path / "run", {"episodes": 400})
    assert ck.read_bytes() == data


def test_mean_loss_scale_divides_the_gradient_by_the_batch_transitions(toy):
    from sketchrl.training.learner import Learner

    norms = {}
    for scale in ("sum", "mean"):
        cfg = toy(loss_scale=scale, grad_clip=0.0)
        env = build_env(cfg, 8)
        agent = build_agent_for(cfg, env)
        s = LockstepSampler(env, torch.Generator().manual_seed(0), 0.9, 50, sparse=True)
        s.restart(0)
        batch = s.sample(agent, 50)
        norms[scale] = Learner(agent, cfg).update(batch)["grad_norm"]
        n = batch.num_transitions
    assert norms["mean"] == pytest.approx(norms["sum"] / n, rel=1e-5)


def test_training_runs_torch_and_numba_on_the_configured_threads(tmp_path):
    import numba

    cfg = TrainConfig(world="craft", episodes=300, num_envs=32, batch_transitions=200, updates_per_round=2,
                      hidden=8, progress=False, tensorboard=False, threads=1)
    torch.set_num_threads(2)
    Trainer(cfg, tmp_path / "r").train()  # the craft world's parallel kernels start numba's threads
    assert torch.get_num_threads() == 1
    assert numba.get_num_threads() == 1
