"""`sketchrl train --world cliff`: the shared trainer drives the Gaussian subpolicies."""

from __future__ import annotations

import dataclasses
import json
import os

import pytest

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; read when mujoco is imported
pytest.importorskip("mujoco")

from sketchrl.agents.continuous import GaussianModularAgent  # noqa: E402
from sketchrl.training.config import TrainConfig  # noqa: E402
from sketchrl.training.trainer import Trainer, resume  # noqa: E402

pytestmark = pytest.mark.mujoco


def tiny(update: str, **kw) -> TrainConfig:
    return dataclasses.replace(
        TrainConfig(), world="cliff", tasks=["path 0", "path 7"], update=update, num_envs=4,
        batch_transitions=120, updates_per_round=2, episodes=12, max_steps=40, max_subtask_steps=20,
        hidden=16, threads=1, tensorboard=False, progress=False, curriculum="none", gamma=0.99, **kw)


@pytest.mark.parametrize("update", ["ac", "ppo"])
def test_train_cliff_writes_metrics_and_a_checkpoint(tmp_path, update):
    trainer = Trainer(tiny(update, ppo_epochs=2, ppo_minibatches=2), tmp_path / "run")
    assert isinstance(trainer.agent, GaussianModularAgent)
    before = [p.detach().clone() for p in trainer.agent.parameters()]
    rows = trainer.train()
    assert rows and rows[-1]["episodes"] >= 12
    written = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert written[-1]["round"] == rows[-1]["round"]
    assert rows[-1]["task_reward"]["path 0"] is not None
    assert (tmp_path / "run" / "checkpoint.pt").exists()
    after = list(trainer.agent.parameters())
    assert any(not b.equal(a.detach()) for b, a in zip(before, after, strict=True))


@pytest.mark.parametrize("extra", [{}, {"obs_norm": True, "critic": "mlp"}], ids=["linear critic", "obs-norm + mlp critic"])
def test_resumed_cliff_run_matches_the_uninterrupted_one(tmp_path, extra):
    whole = Trainer(tiny("ppo", ppo_epochs=1, ppo_minibatches=2, **extra), tmp_path / "whole")
    whole.config.episodes = 24
    whole.train()
    part = Trainer(tiny("ppo", ppo_epochs=1, ppo_minibatches=2, **extra), tmp_path / "part")
    part.train()  # stops after the round that passes 12 episodes
    resumed = resume(tmp_path / "part", {"episodes": 24})
    whole_state, resumed_state = whole.agent.state_dict(), resumed.agent.state_dict()
    assert whole_state.keys() == resumed_state.keys()
    if extra:
        assert whole_state["normaliser.count"] > 0  # the statistics moved and travel in the checkpoint
    for key, value in whole_state.items():
        assert value.equal(resumed_state[key]), key


def test_eval_and_render_play_a_cliff_run(tmp_path):
    from sketchrl.training.evaluate import evaluate, load_run
    from sketchrl.training.render import render_episodes

    Trainer(tiny("ac"), tmp_path / "run").train()
    loaded = load_run(tmp_path / "run")
    result = evaluate(loaded, ["path 0"], episodes=4, num_envs=2)
    row = result["tasks"]["path 0"]
    assert row["episodes"] == 4 and 0.0 <= row["success"] <= 1.0
    greedy = evaluate(loaded, ["path 0"], episodes=2, num_envs=2, greedy=True)
    assert greedy["tasks"]["path 0"]["episodes"] == 2
    try:
        out = render_episodes(loaded, "path 7", tmp_path / "ep.gif", fps=20)
    except Exception as e:  # no usable OpenGL here
        pytest.skip(f"no OpenGL context: {e}")
    assert out["frames"] >= 2 and (tmp_path / "ep.gif").stat().st_size > 0
