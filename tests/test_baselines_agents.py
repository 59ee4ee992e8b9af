"""The joint and independent baselines: sizes from the spec, the sketch one-hot, one policy per task."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sketchrl.agents.base import ObsBatch, SpecInfo
from sketchrl.agents.independent import IndependentAgent
from sketchrl.agents.joint import JointAgent, sketch_onehot
from sketchrl.agents.modular import SymbolMLPs
from sketchrl.agents.registry import agent_class
from sketchrl.sketch import SketchVecEnv
from sketchrl.spec import parse_world_spec
from sketchrl.training.config import TrainConfig
from sketchrl.worlds.base import World

BASE_TASKS = [
    {"name": "one", "sketch": ["a"]},
    {"name": "two", "sketch": ["a", "b"]},
    {"name": "three", "sketch": ["b", "a", "c"]},
]


class TinyWorld(World):
    """Three features, nothing happens; enough to build agents from a spec."""

    name = "tiny"
    action_names = ("x", "y")
    feature_size = 3

    def reset(self, mask, tasks, states):
        pass

    def step(self, actions, acting):
        return np.zeros(self.num_envs, np.float32), np.zeros(self.num_envs, bool)

    def goal_reached(self, tasks):
        return np.zeros(self.num_envs, bool)

    def write_features(self, out, rows=None):
        out[:] = 0.0


def spec_info(tasks=BASE_TASKS, collapse=False) -> SpecInfo:
    spec = parse_world_spec({"world": {"name": "tiny"}, "tasks": tasks}, "tiny.toml")
    return SpecInfo.from_env(SketchVecEnv(TinyWorld(spec, 1), collapse_sketches=collapse))


def test_joint_input_size_follows_the_spec():
    agent = JointAgent(spec_info(), TrainConfig(agent="joint").agent_config())
    # 3 features + 3 positions x 3 symbols
    assert agent.input_size == 3 + 3 * 3
    longer = [*BASE_TASKS, {"name": "four", "sketch": ["a", "b", "c", "d"]}]
    agent = JointAgent(spec_info(longer), TrainConfig(agent="joint").agent_config())
    assert agent.input_size == 3 + 4 * 4
    assert agent.policy.w1.shape[0] == 3 + 4 * 4


def test_joint_sketch_slots_widen_the_input_with_zero_slots_and_shrink_the_init():
    info = spec_info()
    wide = JointAgent(info, TrainConfig(agent="joint", joint_sketch_slots=5).agent_config())
    narrow = JointAgent(info, TrainConfig(agent="joint").agent_config())
    assert wide.input_size == 3 + 3 * 5 and narrow.input_size == 3 + 3 * 3
    code = wide.sketch_code.reshape(3, 3, 5)  # task, position, slot
    assert float(code[:, :, 3:].abs().sum()) == 0.0  # the extra slots are never set
    np.testing.assert_array_equal(code[:, :, :3].numpy(), narrow.sketch_code.reshape(3, 3, 3).numpy())
    # unit scaling over the wider fan-in: 1.43 sqrt(3 / 18) against 1.43 sqrt(3 / 12)
    assert float(wide.policy.w1.detach().abs().max()) <= 1.43 * (3 / 18) ** 0.5 < float(narrow.policy.w1.detach().abs().max())
    with pytest.raises(ValueError, match="fewer than the world's 3 symbols"):
        JointAgent(info, TrainConfig(agent="joint", joint_sketch_slots=2).agent_config())
    with pytest.raises(ValueError, match="--joint-sketch-slots must be an integer >= 1"):
        TrainConfig(agent="joint", joint_sketch_slots=0).validate()


def test_sketch_onehot_of_a_known_task():
    info = spec_info()
    code = sketch_onehot(info.sketch_table, info.num_symbols).reshape(3, 3, 3)  # task, position, symbol
    a, b, c = (info.symbol_names.index(s) for s in "abc")
    three = info.task_names.index("three")
    expected = np.zeros((3, 3), np.float32)
    expected[0, b] = expected[1, a] = expected[2, c] = 1.0
    np.testing.assert_array_equal(code[three], expected)
    one = info.task_names.index("one")
    assert code[one].sum() == 1.0 and code[one, 0, a] == 1.0


def test_joint_sparse_and_dense_inputs_give_the_same_logits():
    info = spec_info()
    agent = JointAgent(info, TrainConfig(agent="joint", seed=3).agent_config())
    gen = torch.Generator().manual_seed(0)
    features = (torch.rand(6, 3, generator=gen) > 0.5).float() * torch.rand(6, 3, generator=gen)
    task = torch.tensor([0, 1, 2, 2, 1, 0])
    dense = ObsBatch(task=task, symbol=torch.zeros_like(task), features=features)
    values, indices = torch.sort(features, dim=1, descending=True)  # nonzeros first, zeros = padding
    sparse = ObsBatch(task=task, symbol=torch.zeros_like(task), active_indices=indices, active_values=values)
    torch.testing.assert_close(agent.forward_policy(dense), agent.forward_policy(sparse))
    # the fast forward is the plain MLP over the written-out input (features ++ sketch one-hot)
    plain = SymbolMLPs(1, agent.input_size, 128, info.num_actions, -3.0, torch.Generator())
    plain.load_state_dict(agent.policy.state_dict())
    for obs in (dense, sparse):
        torch.testing.assert_close(agent.forward_policy(obs), plain(agent.policy_input(obs)))
    assert agent.policy_input(dense).features.shape == (6, agent.input_size)
    # with counts (the sampler's form): padding past each row's count is never read
    counts = (features != 0).sum(1).to(torch.int32)
    junk = torch.where(torch.arange(3) < counts.unsqueeze(1), indices, torch.full_like(indices, 2))
    counted = ObsBatch(task=task, symbol=torch.zeros_like(task), active_indices=junk.to(torch.int32),
                       active_values=torch.where(torch.arange(3) < counts.unsqueeze(1), values, 9.0),
                       active_counts=counts)
    torch.testing.assert_close(agent.forward_policy(dense), agent.forward_policy(counted))
    # the sketch one-hot really reaches the policy: same features, different tasks, different logits
    same = ObsBatch(task=torch.tensor([0, 2]), symbol=torch.zeros(2, dtype=torch.long),
                    features=torch.zeros(2, 3))
    logits = agent.forward_policy(same)
    assert logits.shape == (2, info.num_actions)
    assert not torch.allclose(logits[0], logits[1])
    assert torch.all(logits[:, -1] < logits[:, :-1].min(1).values)  # STOP starts at bias -3


def test_joint_critic_follows_the_config():
    info = spec_info()
    assert JointAgent(info, TrainConfig(agent="joint").agent_config()).critic.kind == "state+task"
    assert JointAgent(info, TrainConfig(agent="joint", critic="task").agent_config()).critic.kind == "task"


def test_independent_has_one_subpolicy_per_task():
    assert IndependentAgent.collapse_sketches and IndependentAgent.max_subtask_steps == 100
    info = spec_info(collapse=True)
    agent = agent_class("independent")(info, TrainConfig(agent="independent").agent_config())
    assert isinstance(agent, IndependentAgent)
    assert agent.policies.num_symbols == info.num_tasks == 3
    assert info.symbol_names == ("one", "two", "three")
    # rows of different tasks use different weights, so the same features give different logits
    obs = ObsBatch(task=torch.arange(3), symbol=torch.arange(3), features=torch.ones(3, 3))
    logits = agent.forward_policy(obs)
    assert not torch.allclose(logits[0], logits[1]) and not torch.allclose(logits[1], logits[2])


def test_sketch_onehot_rejects_symbols_out_of_range():
    with pytest.raises(ValueError, match="names symbol 5"):
        sketch_onehot(np.array([[0, 5]]), 3)
