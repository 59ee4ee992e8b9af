"""Distributed sampling on a local Ray instance: same numbers as the local sampler, faults, resume.

Needs the ``ray`` extra; the tests that need it skip only when ``import ray``
raises ImportError. One Ray instance (2 CPUs) serves the whole module.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from sketchrl.training.trainer import Trainer, load_run_config

TINY = dict(world="craft", num_envs=16, batch_transitions=200, updates_per_round=4, progress=False,
            tensorboard=False)


def _strip(rows: list[dict]) -> list[dict]:
    """Metrics rows without what depends on the clock or on the sampler's kind."""
    return [{k: v for k, v in r.items() if k not in ("timing", "wall_seconds", "episodes_per_second", "sampler")}
            for r in rows]


# --- without ray ---------------------------------------------------------------------
def test_split_envs_and_seeds() -> None:
    from sketchrl.training.ray_sampler import split_envs, worker_seed

    assert split_envs(256, 1) == [256]
    assert split_envs(10, 3) == [4, 3, 3]
    assert sum(split_envs(257, 8)) == 257
    assert worker_seed(5, 0) == 5  # worker 0's first incarnation draws the local sampler's env streams
    seeds = {worker_seed(5, k, i) for k in range(4) for i in range(3)}
    assert len(seeds) == 12


def test_config_rules() -> None:
    with pytest.raises(ValueError, match="--workers .*needs --ray"):
        TrainConfig(workers=2).validate()
    with pytest.raises(ValueError, match="--workers .*<= --num-envs"):
        TrainConfig(ray="local", workers=9, num_envs=8).validate()
    TrainConfig(ray="auto", workers=4).validate()


def test_cli_flag_parses_optional_address() -> None:
    import argparse

    from sketchrl.training.config import add_config_arguments, config_from_args

    p = argparse.ArgumentParser()
    add_config_arguments(p)
    assert config_from_args(p.parse_args(["--ray", "--workers", "2"])).ray == "local"
    assert config_from_args(p.parse_args(["--ray", "host:6379"])).ray == "host:6379"
    assert config_from_args(p.parse_args([])).ray is None


def test_clear_error_without_ray(monkeypatch: pytest.MonkeyPatch) -> None:
    from sketchrl.training import ray_sampler

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ImportError, match=r"pip install 'sketchrl\[ray\]'"):
        ray_sampler.import_ray()


def test_cli_says_how_to_install_ray(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    from sketchrl import cli

    monkeypatch.setitem(sys.modules, "ray", None)
    rc = cli.main(["train", "--world", "craft", "--num-envs", "4", "--episodes", "10", "--ray",
                   "--progress", "false", "--out", str(tmp_path / "run")])
    assert rc == 2
    assert "sketchrl train: error: --ray needs the ray package: pip install 'sketchrl[ray]'" in capsys.readouterr().err


def test_concat_batches_keeps_episodes_in_order() -> None:
    from sketchrl.agents.base import ObsBatch
    from sketchrl.training.ray_sampler import concat_batches
    from sketchrl.training.sampler import Batch

    def batch(n: int, width: int, tag: float) -> Batch:
        obs = ObsBatch(torch.zeros(n, dtype=torch.int64), torch.zeros(n, dtype=torch.int64),
                       active_indices=torch.ones(n, width, dtype=torch.int64),
                       active_values=torch.full((n, width), tag))
        return Batch(obs, torch.full((n,), tag), torch.full((n,), tag), torch.ones(n, dtype=torch.bool),
                     np.array([0]), np.array([tag]), np.array([n]), torch.full((n,), tag))

    out = concat_batches([batch(3, 2, 1.0), batch(2, 4, 2.0)])
    assert out.num_transitions == 5 and out.num_episodes == 2
    assert out.obs.active_values.shape == (5, 4)
    assert out.obs.active_values[0].tolist() == [1.0, 1.0, 0.0, 0.0]  # padding: value 0 at index 0
    assert out.obs.active_indices[0].tolist() == [1, 1, 0, 0]
    assert out.episode_length.tolist() == [3, 2]
    assert out.returns.tolist() == [1.0, 1.0, 1.0, 2.0, 2.0]


# --- on a local Ray instance -------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray", exc_type=ImportError)
    os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_one_worker_equals_local_sampler(ray_local, tmp_path: Path) -> None:
    """With one Ray worker the run's metrics and weights are the local sampler's, bit for bit."""
    # the Ray sampler records no behaviour probabilities: auto resolves to the synchronous, uncorrected
    # update there, so the local run is asked for the same
    local = Trainer(TrainConfig(**TINY, episodes=150, overlap=False, off_policy_correction="none"), tmp_path / "local")
    local.train()
    remote = Trainer(TrainConfig(**TINY, episodes=150, ray="local", workers=1), tmp_path / "ray")
    remote.train()
    a, b = runs.read_metrics(tmp_path / "local"), runs.read_metrics(tmp_path / "ray")
    assert len(a) >= 2
    assert _strip(a) == _strip(b)
    assert b[-1]["sampler"]["workers"] == 1
    assert "sample_ray_overhead" in b[-1]["timing"]
    for k, v in local.agent.state_dict().items():
        assert torch.equal(v, remote.agent.state_dict()[k]), k
    assert torch.equal(local.generator.get_state(), remote.generator.get_state())


def test_killed_worker_is_replaced_no_episode_counted_twice(ray_local, tmp_path: Path) -> None:
    """SIGKILL a worker mid-round: the run goes on, its in-flight episodes are dropped, none counted twice.

    (The default suite's one Ray test: ~15 s with Ray's start-up; the others are marked slow.)
    """
    trainer = Trainer(TrainConfig(**TINY, episodes=150, ray="local", workers=2), tmp_path / "run")
    sampler = trainer.sampler
    sampler.ledger = []
    inner = sampler.sample
    state = {"calls": 0, "killed_pid": None, "ledger_at_kill": 0}

    def sample(agent, m):
        state["calls"] += 1
        if state["calls"] == 6:  # round 2, second update
            state["ledger_at_kill"] = len(sampler.ledger)
            state["killed_pid"] = sampler.kill_worker(1)
        return inner(agent, m)

    sampler.sample = sample
    trainer.train()
    rows = runs.read_metrics(tmp_path / "run")
    assert trainer.finished and rows[-1]["episodes"] == trainer.episodes
    faults = [r["sampler"] for r in rows]
    assert sum(f["worker_restarts"] for f in faults) == 1
    assert all(f["duplicate_episodes"] == 0 for f in faults)
    per_round = np.diff([0] + [r["episodes"] for r in rows])
    assert per_round.tolist() == [f["episodes_delivered"] for f in faults]
    assert faults[1]["failed_calls"] == 1 and faults[1]["episodes_dropped_at_least"] == 8
    assert sampler.pids[1] != state["killed_pid"]
    ledger = sampler.ledger
    # every counted episode was delivered exactly once, and every delivered one was counted
    assert len(ledger) == len(set(ledger)) == trainer.episodes
    # after the kill, nothing of the dead incarnation ever arrives
    after = ledger[state["ledger_at_kill"]:]
    assert not [e for e in after if e[0] == 1 and e[1] == 0]
    assert any(e[0] == 1 and e[1] == 1 for e in after)


@pytest.mark.slow
def test_resume_with_two_workers_equals_uninterrupted(ray_local, tmp_path: Path) -> None:
    """Two workers: stopping after round 2 and resuming gives the uninterrupted run's rows."""
    cfg = TrainConfig(**TINY, ray="local", workers=2, episodes=170)
    whole = Trainer(cfg, tmp_path / "whole")
    whole.train()
    part = Trainer(cfg, tmp_path / "part")
    part._round(None)  # stop after two rounds, as if the driver were killed at a round boundary
    part._round(None)
    part.logger.close()
    part.sampler.close()
    assert len(runs.read_metrics(tmp_path / "part")) < len(runs.read_metrics(tmp_path / "whole"))
    resumed = Trainer(load_run_config(tmp_path / "part"), tmp_path / "part", resume=True)
    resumed.train()
    assert _strip(runs.read_metrics(tmp_path / "part")) == _strip(runs.read_metrics(tmp_path / "whole"))
    for k, v in whole.agent.state_dict().items():
        assert torch.equal(v, resumed.agent.state_dict()[k]), k


@pytest.mark.slow
def test_killed_driver_resumes(tmp_path: Path) -> None:
    """SIGKILL the `sketchrl train --ray` process after its first checkpoint; --resume finishes the run
    with the rows of an uninterrupted run."""
    pytest.importorskip("ray", exc_type=ImportError)
    env = {**os.environ, "RAY_AUTH_MODE": "disabled"}
    args = [sys.executable, "-m", "sketchrl.cli", "train", "--world", "craft", "--num-envs", "16",
            "--batch-transitions", "200", "--updates-per-round", "4", "--episodes", "400", "--progress", "false",
            "--tensorboard", "false", "--ray", "--workers", "2"]
    subprocess.run([*args, "--out", str(tmp_path / "whole")], env=env, check=True, capture_output=True)
    run_dir = tmp_path / "killed"
    proc = subprocess.Popen([*args, "--out", str(run_dir)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while not (run_dir / runs.CHECKPOINT).exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(runs.read_metrics(run_dir, strict=False))
    assert done < len(runs.read_metrics(tmp_path / "whole"))
    subprocess.run([sys.executable, "-m", "sketchrl.cli", "train", "--resume", str(run_dir)], env=env,
                   check=True, capture_output=True)
    assert _strip(runs.read_metrics(run_dir)) == _strip(runs.read_metrics(tmp_path / "whole"))
