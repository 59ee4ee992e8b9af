"""Option-critic as the authors ran it (``--oc-variant authors``): K fresh options under the Q controller."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from sketchrl.cli import main
from sketchrl.training import adaptation as ad
from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from training_toy import stable

TASKS = ["make plank", "make stick"]


def config(**kw) -> TrainConfig:
    base = dict(world="craft", agent="option-critic", oc_variant="authors", tasks=TASKS, episodes=1500,
                num_envs=16, threads=1, progress="off", tensorboard=False)
    return TrainConfig(**{**base, **kw}).validate()


def small(trainer: ad.AdaptationTrainer) -> ad.AdaptationTrainer:
    trainer.config.batch_transitions, trainer.config.iterations_per_round = 400, 4
    return trainer


def test_the_options_are_k_fresh_subpolicies_tied_to_no_symbol(tmp_path):
    t = ad.options_trainer(config(), tmp_path / "run")
    assert t.skills.names == tuple(f"option {i}" for i in range(8))  # K = 8 on craft (the paper's)
    assert t.num_choices == 9  # the options and "terminate"
    assert t.agent.policies.num_symbols == 8  # one subpolicy per option, none per sketch symbol
    assert t.tasks == TASKS and t.config.task_weighting  # the run's tasks, weighted by the default curriculum
    saved = runs.read_config(tmp_path / "run")
    assert saved.agent == "option-critic" and saved.oc_variant == "authors"
    # config.json records what the adaptation trainer does, not the defaults' "auto" (decided for the shared one)
    assert (saved.learner, saved.off_policy_correction, saved.overlap) == ("torch", "none", False)
    assert ad.options_trainer(config(options=3), tmp_path / "k3").skills.names == ("option 0", "option 1", "option 2")


def test_tasks_are_drawn_by_one_minus_last_rounds_reward(tmp_path):
    t = small(ad.options_trainer(config(), tmp_path / "run"))
    row = t._round(None)
    r = np.array([row["task_reward"][name] for name in TASKS])
    idx, weights = t.curriculum.weights()
    assert [t.env.spec.task_names[i] for i in idx] == TASKS
    np.testing.assert_allclose(weights, 1 - r + 0.01)
    t._round(None)  # the round draws with them
    p = t.env.task_probabilities[t.task_idx]
    np.testing.assert_allclose(p, (1 - r + 0.01) / (1 - r + 0.01).sum())


def test_uniform_draws_without_the_weighting_curriculum(tmp_path):
    t = small(ad.options_trainer(config(curriculum="none"), tmp_path / "run"))
    assert not t.config.task_weighting
    t._round(None)
    np.testing.assert_allclose(t.env.task_probabilities[t.task_idx], [0.5, 0.5])


def test_a_resumed_run_equals_the_uninterrupted_one(tmp_path):
    whole = small(ad.options_trainer(config(episodes=900), tmp_path / "whole"))
    rows = whole.train()
    assert len(rows) >= 2
    part = small(ad.options_trainer(config(episodes=rows[0]["episodes"]), tmp_path / "part"))
    part.train()
    resumed = small(ad.options_trainer(config(episodes=900), tmp_path / "part", resume=True))
    assert resumed.machine_note is None
    resumed.train()
    assert [s["episodes"] for s in runs.read_machine(tmp_path / "part")] == [0, rows[0]["episodes"]]
    ad.options_trainer(config(episodes=900), tmp_path / "part", resume=True, save=False)  # as sketchrl eval opens it
    assert len(runs.read_machine(tmp_path / "part")) == 2
    assert stable(runs.read_metrics(tmp_path / "whole")) == stable(runs.read_metrics(tmp_path / "part"))
    assert torch.equal(whole.q.weight, resumed.q.weight)
    for x, y in zip(whole.agent.state_dict().values(), resumed.agent.state_dict().values(), strict=True):
        assert torch.equal(x, y)


def test_the_controller_q_starts_at_zero_or_at_the_authors_unit_scaling_draw(tmp_path):
    zero = ad.options_trainer(config(), tmp_path / "zeros")
    assert not zero.q.weight.any() and not zero.q.bias.any()
    drawn = ad.options_trainer(config(controller_init="unit-scaling"), tmp_path / "unit")
    bound = 1.43 * (3.0 / drawn.feature_size) ** 0.5  # U(+-1.43 sqrt(3 / fan_in)), fan_in = the features
    w = drawn.q.weight
    assert w.abs().max() <= bound and w.abs().max() > 0.95 * bound
    assert abs(float(w.detach().mean())) < 0.02 * bound and not drawn.q.bias.any()
    assert torch.equal(drawn.target_q.weight, w)  # the target starts as a copy
    assert json.loads((tmp_path / "unit" / ad.ADAPT_CONFIG).read_text())["controller"]["init"] == "unit-scaling"
    again = ad.options_trainer(config(controller_init="unit-scaling"), tmp_path / "again")
    assert torch.equal(again.q.weight, w)  # drawn from the run's seed
    other = ad.options_trainer(config(controller_init="unit-scaling", seed=1), tmp_path / "seed1")
    assert not torch.equal(other.q.weight, w)
    # an untrained unit-scaling controller is greedy over a state-dependent Q, not uniform
    q = drawn.q(torch.zeros(64, dtype=torch.int64), torch.rand(64, drawn.feature_size))
    assert q.argmax(dim=1).unique().numel() > 1


def test_the_controller_init_belongs_to_the_authors_option_critic():
    with pytest.raises(ValueError, match="--controller-init"):
        TrainConfig(world="craft", agent="modular", controller_init="unit-scaling").validate()
    with pytest.raises(ValueError, match="--controller-init"):
        config(controller_init="ones")


def test_the_variant_belongs_to_option_critic():
    with pytest.raises(ValueError, match="--oc-variant"):
        TrainConfig(world="craft", agent="modular", oc_variant="authors").validate()
    with pytest.raises(ValueError, match="--oc-variant"):
        TrainConfig(world="craft", agent="option-critic", oc_variant="mine").validate()


def test_cli_trains_resumes_evaluates_and_refuses_to_render(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", "--world", "craft", "--agent", "option-critic", "--oc-variant", "authors", "--tasks", *TASKS,
            "--episodes", "300", "--num-envs", "16", "--progress", "lines", "--tensorboard", "false", "--out", str(run)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "round 1:" in out and "make plank" in out
    assert (run / "train.log").read_text().startswith("round 1:")
    before = len(runs.read_metrics(run))
    assert main(["train", "--resume", str(run), "--episodes", "600", "--progress", "off"]) == 0
    assert len(runs.read_metrics(run)) > before
    assert main(["eval", str(run), "--episodes", "20"]) == 0
    result = json.loads((run / "eval.json").read_text()) if (run / "eval.json").exists() else json.loads(
        next((run / "eval").glob("*.json")).read_text())
    assert set(result["tasks"]) == set(TASKS) and all(t["episodes"] >= 20 for t in result["tasks"].values())
    capsys.readouterr()
    assert main(["render", str(run), "--task", "make plank", "--out", str(tmp_path / "x.gif")]) != 0
    assert "controller" in capsys.readouterr().err


def test_held_out_tasks_are_adapted_to_with_the_trained_options(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--world", "craft", "--agent", "option-critic", "--oc-variant", "authors",
                 "--tasks", *TASKS, "make cloth", "--hold-out", "make cloth", "--episodes", "300", "--num-envs", "16",
                 "--controller-replay", "per-task", "--progress", "off", "--tensorboard", "false", "--out", str(run)]) == 0
    assert json.loads((run / "adapt.json").read_text())["tasks"] == TASKS  # never trains the held-out task
    trained = torch.load(run / "checkpoint.pt", weights_only=False)["agent"]
    assert main(["adapt", str(run), "--episodes", "300", "--num-envs", "16", "--progress", "false",
                 "--tensorboard", "false"]) == 0
    assert "8 skills + terminate" in capsys.readouterr().out
    adapt = json.loads((run / "adapt" / "adapt.json").read_text())
    assert adapt["tasks"] == ["make cloth"] and adapt["source"] == str(run)
    assert adapt["controller"]["replay_scope"] == "per-task"  # the run's own controller layout, unasked
    first = json.loads((run / "adapt" / "metrics.jsonl").read_text().splitlines()[0])
    assert set(first["task_reward"]) == {"make cloth"}
    loaded = ad.load_source(run)  # the options it sequences are the run's trained ones
    for name, value in trained.items():
        assert torch.equal(loaded.agent.state_dict()[name], value)
    assert main(["adapt", str(run), "--episodes", "50", "--num-envs", "16", "--controller-replay", "shared",
                 "--out", str(tmp_path / "shared"), "--progress", "false", "--tensorboard", "false"]) == 0
    assert json.loads((tmp_path / "shared" / "adapt.json").read_text())["controller"]["replay_scope"] == "shared"


def test_a_run_killed_between_checkpoints_resumes_from_the_last_one_exactly(tmp_path):
    whole = small(ad.options_trainer(config(episodes=900), tmp_path / "whole"))
    whole.train()
    cut = small(ad.options_trainer(config(episodes=900), tmp_path / "cut"))
    cut.config.checkpoint_seconds = 1e9  # only the first round writes one
    cut._round(None)
    cut._round(None)  # its row is logged, its state is not saved: the process dies here
    cut.logger.close()
    assert len(runs.read_metrics(tmp_path / "cut")) == 2
    resumed = small(ad.options_trainer(config(episodes=900), tmp_path / "cut", resume=True))
    assert resumed.round == 1
    resumed.train()
    assert stable(runs.read_metrics(tmp_path / "whole")) == stable(runs.read_metrics(tmp_path / "cut"))


def test_a_per_task_q_step_is_each_tasks_own_step_on_its_own_batch():
    from sketchrl.agents.controller import (
        LinearQ,
        PerTaskReplay,
        QSettings,
        q_step,
        q_step_per_task,
        sync_target,
    )
    g = torch.Generator().manual_seed(0)
    f, tasks, choices, b = 6, 3, 4, 32

    def sparse_rows() -> torch.Tensor:  # mostly zeros, as the craft features are
        return torch.rand(b, f, generator=g) * (torch.rand(b, f, generator=g) < 0.4)

    def batch(task: int) -> dict[str, torch.Tensor]:
        return {"task": torch.full((b,), task), "features": sparse_rows(),
                "choice": torch.randint(0, choices, (b,), generator=g), "reward": torch.rand(b, generator=g),
                "next_features": sparse_rows(), "done": torch.rand(b, generator=g) < 0.3}

    def fresh() -> tuple[LinearQ, LinearQ, torch.optim.Optimizer]:
        q, target = LinearQ(tasks, f, choices, init="unit-scaling", seed=3), LinearQ(tasks, f, choices)
        sync_target(q, target)
        with torch.no_grad():
            target.weight.mul_(0.5)  # a target that differs from the Q, so the max in the target matters
        return q, target, torch.optim.RMSprop(q.parameters(), lr=0.01, alpha=0.9, eps=1e-5)

    b0, b2 = batch(0), batch(2)
    # the per-task step's input: each task's rows through its own replay
    replay = PerTaskReplay(tasks, f, QSettings(replay=b, replay_good=1))
    for rows in (b0, b2):
        replay.push_episode({k: v.numpy() for k, v in rows.items()}, success=False)
    stacked = replay.sample([0, 2], b, np.random.default_rng(0))

    def dense(k: int, name: str) -> torch.Tensor:  # block k's states, decoded from their nonzeros
        out = torch.zeros(b, f)
        return out.scatter_add_(1, stacked[f"{name}index"][k], stacked[f"{name}value"][k])

    joint, joint_target, joint_opt = fresh()
    loss = q_step_per_task(joint, joint_target, joint_opt, torch.tensor([0, 2]), stacked, 0.8)
    own_losses = []
    for k, task in enumerate((0, 2)):
        own, own_target, own_opt = fresh()  # the dense step of the shared controller, on the same rows
        rows = {"task": stacked["task"][k], "features": dense(k, ""), "choice": stacked["choice"][k],
                "reward": stacked["reward"][k], "next_features": dense(k, "next_"), "done": stacked["done"][k]}
        assert (rows["task"] == task).all()
        own_losses.append(q_step(own, own_target, own_opt, rows, 0.8))
        cols = slice(task * choices, (task + 1) * choices)
        torch.testing.assert_close(joint.weight[:, cols], own.weight[:, cols])
        torch.testing.assert_close(joint.bias[cols], own.bias[cols])
    assert loss == pytest.approx(sum(own_losses) / 2, rel=1e-5)
    untouched = fresh()[0]
    torch.testing.assert_close(joint.weight[:, choices:2 * choices], untouched.weight[:, choices:2 * choices])


def test_a_rare_tasks_successes_stay_in_its_own_replay():
    from sketchrl.agents.controller import DecisionReplay, PerTaskReplay, QSettings
    settings = QSettings(replay=50, replay_good=10)

    def episode(task: int, n: int = 2, width: int = 1) -> dict[str, np.ndarray]:
        features = np.zeros((n, 5), np.float32)
        features[:, :width] = task + 0.5
        return {"task": np.full(n, task), "features": features, "choice": np.zeros(n, int),
                "reward": np.ones(n, np.float32), "next_features": np.zeros((n, 5), np.float32),
                "done": np.arange(n) == n - 1}

    shared, per_task = DecisionReplay(5, settings), PerTaskReplay(2, 5, settings)
    for replay in (shared, per_task):
        replay.push_episode(episode(1, width=3), success=True)  # the rare task's one success, 3 nonzeros a row
        for _ in range(40):
            replay.push_episode(episode(0), success=True)  # the easy task's many
    assert not (shared.good.task[: shared.good.size] == 1).any()  # pushed out of the shared replay
    assert per_task.sizes(1) == (2, 2) and per_task.sizes(0) == (50, 10)
    assert per_task.ready(warmup=3) == [0]  # task 1 holds 2 decisions, not yet 3
    rows = per_task.sample([1, 0], 8, np.random.default_rng(0))
    assert rows["index"].shape == (2, 8, 3)  # padded to the widest row
    assert (rows["task"][0] == 1).all() and (rows["task"][1] == 0).all()  # each task draws from its own
    dense = np.zeros((8, 5), np.float32)
    np.put_along_axis(dense, rows["index"][0].numpy(), rows["value"][0].numpy(), axis=1)
    np.testing.assert_array_equal(dense, episode(1, n=8, width=3)["features"])  # the sparse rows decode exactly
    assert rows["value"][1, :, 1:].eq(0).all()  # task 0's rows: one nonzero, the rest padding
    with pytest.raises(ValueError, match="one task"):
        per_task.push_episode({**episode(0), "task": np.array([0, 1])}, success=False)


def test_per_task_controller_steps_once_per_100_episodes_and_resumes_exactly(tmp_path):
    cfg = dict(episodes=900, controller_replay="per-task")
    whole = small(ad.options_trainer(config(**cfg), tmp_path / "whole"))
    assert whole.per_task and json.loads((tmp_path / "whole" / ad.ADAPT_CONFIG).read_text())[
        "controller"]["replay_scope"] == "per-task"
    whole.settings = dataclasses.replace(whole.settings, warmup=20)
    rows = whole.train()
    assert whole.q_ticks == whole.episodes // 100 and whole.episodes_to_tick == whole.episodes % 100
    assert whole.q_steps >= 1 and whole.q.weight.any()
    assert rows[-1]["epsilon"] == pytest.approx(0.2 * (1 - whole.q_ticks / 2000))
    part = small(ad.options_trainer(config(**{**cfg, "episodes": rows[0]["episodes"]}), tmp_path / "part"))
    part.settings = whole.settings
    part.train()
    resumed = small(ad.options_trainer(config(**cfg), tmp_path / "part", resume=True))
    resumed.settings = whole.settings
    resumed.train()
    assert stable(runs.read_metrics(tmp_path / "whole")) == stable(runs.read_metrics(tmp_path / "part"))
    assert torch.equal(whole.q.weight, resumed.q.weight)
    with pytest.raises(ValueError, match="--controller-replay"):
        TrainConfig(world="craft", agent="modular", controller_replay="per-task").validate()
