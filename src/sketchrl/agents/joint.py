"""The joint baseline (docs/paper.md section 7): one policy for every task, told the whole sketch.

The policy is a single MLP (one hidden layer of ``hidden`` ReLU units, logits
over the world's actions + STOP) whose input is the world's features followed by
a one-hot encoding of the task's whole sketch: ``max_sketch_length`` positions x
``num_symbols`` slots (``joint_sketch_slots`` if larger: the extra slots stay 0),
position k holding the k-th symbol (all zeros past the sketch's end). Both sizes
come from the sketch table of the world file, so a world file with longer
sketches or more symbols gives a wider input.

It is the modular agent's MLP stack with a single "symbol" over the widened
input; critics and STOP rules are the same as the modular agent's. The forward
pass never builds the widened rows: the first layer is the features' product
(sparse or dense) plus the per-task product of the sketch one-hot with the
sketch part of the weight, ``(code @ W1[F:])[task]`` (a (tasks x H) table), which
is the same function with a handful of tensor operations per batch. The policy is
not told the sketch pointer; like the modular agent it sees only features (and
here the sketch).

The critic reads the features alone by default. With ``critic_init
"unit-scaling"`` it is the authors' critic: the same input as the policy
(features ++ sketch one-hot), its weights drawn by unit scaling over that width.
The sketch part is then a learnt per-task offset held in the sketch slots' own
weights, as in their code.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from sketchrl.agents.ac_gradient import ac_gradients
from sketchrl.agents.base import Agent, ObsBatch, SpecInfo
from sketchrl.agents.config import AgentConfig
from sketchrl.agents.critic import Critic, critic_seed
from sketchrl.agents.modular import SymbolMLPs
from sketchrl.agents.policy import CategoricalStop
from sketchrl.agents.sampler_forward import SamplerForward
from sketchrl.agents.sparse import sparse_linear


def sketch_onehot(sketch_table: np.ndarray, num_symbols: int) -> np.ndarray:
    """(num_tasks, max_len * num_symbols) float32: slot ``k * num_symbols + s`` is 1 when step k is symbol s."""
    table = np.asarray(sketch_table)
    if table.ndim != 2:
        raise ValueError(f"sketch_table must be (num_tasks, max_len), got shape {table.shape}")
    if table.max() >= num_symbols:
        raise ValueError(f"sketch_table names symbol {int(table.max())} but there are {num_symbols} symbols")
    tasks, length = table.shape
    out = np.zeros((tasks, length * num_symbols), np.float32)
    task, pos = np.nonzero(table >= 0)
    out[task, pos * num_symbols + table[task, pos]] = 1.0
    return out


def joint_sketch_code(info: SpecInfo, config: AgentConfig) -> np.ndarray:
    """The joint agents' sketch one-hot: ``config.joint_sketch_slots`` slots per position (default: one per symbol)."""
    slots = info.num_symbols if config.joint_sketch_slots is None else int(config.joint_sketch_slots)
    if slots < info.num_symbols:
        raise ValueError(f"joint_sketch_slots {slots} is fewer than the world's {info.num_symbols} symbols")
    return sketch_onehot(info.sketch_table, slots)


class SketchConditionedMLP(SymbolMLPs):
    """One MLP over ``features ++ sketch_code[task]``; parameters as ``SymbolMLPs(1, F + C, ...)``."""

    def __init__(self, feature_size: int, sketch_code: torch.Tensor, hidden: int, num_actions: int,
                 stop_bias: float, generator: torch.Generator, init: str = "torch"):
        super().__init__(1, feature_size + sketch_code.shape[1], hidden, num_actions, stop_bias, generator, init)
        self.features_only = feature_size
        self.register_buffer("sketch_code", sketch_code, persistent=False)

    def hidden_layer(self, obs: ObsBatch) -> torch.Tensor:
        f = self.features_only
        sketch = (self.sketch_code @ self.w1[f:])[obs.task]
        if obs.sparse:
            offset = torch.zeros(len(obs), dtype=torch.int64)
            pre = sparse_linear(self.w1, obs.active_indices, obs.active_values, obs.active_counts, offset)
        else:
            pre = obs.features @ self.w1[:f]
        return torch.relu(pre + sketch + self.b1[0])

    def forward(self, obs: ObsBatch) -> torch.Tensor:
        """Logits (B, A) of the raw observation (features only; the sketch comes from ``obs.task``)."""
        return self.hidden_layer(obs) @ self.w2 + self.b2[0]


class JointAgent(Agent):
    """One shared policy over features + sketch one-hot; critics keyed by task."""

    name = "joint"
    accepts_sparse = True

    def __init__(self, info: SpecInfo, config: AgentConfig):
        super().__init__(info, config)
        self.policy_output = CategoricalStop()
        code = joint_sketch_code(info, config)
        self.sketch_size = code.shape[1]
        self.input_size = info.feature_size + self.sketch_size
        # the sketch part of every task as (index, value) pairs, padded with value 0
        length = info.sketch_table.shape[1]
        idx = np.zeros((info.num_tasks, length), np.int64)
        val = np.zeros((info.num_tasks, length), np.float32)
        for t in range(info.num_tasks):
            (slots,) = np.nonzero(code[t])
            idx[t, : len(slots)] = info.feature_size + slots
            val[t, : len(slots)] = 1.0
        self.register_buffer("sketch_code", torch.from_numpy(code), persistent=False)
        self.register_buffer("sketch_index", torch.from_numpy(idx), persistent=False)
        self.register_buffer("sketch_value", torch.from_numpy(val), persistent=False)
        self.register_buffer("sketch_lengths", torch.from_numpy(np.asarray(info.sketch_lengths, np.int64)),
                             persistent=False)
        gen = torch.Generator().manual_seed(int(config.seed))
        self.policy = SketchConditionedMLP(info.feature_size, torch.from_numpy(code), config.hidden,
                                           info.num_actions, config.stop_bias, gen, config.init)
        #: does the critic read the policy's input (features ++ sketch), as the authors' did?
        self.critic_reads_sketch = config.critic_init == "unit-scaling"
        critic_width = self.input_size if self.critic_reads_sketch else info.feature_size
        self.critic = Critic(config.critic, info.num_tasks, critic_width, seed=critic_seed(config.seed),
                             init=config.critic_init)

    def policy_input(self, obs: ObsBatch) -> ObsBatch:
        """The observation with the sketch one-hot appended, under the single symbol 0.

        The policy's input written out (for checks and tools; the forward pass
        computes the same product without building it).

        Sparse rows get the sketch's slots written right after their own
        ``counts`` active entries (over padding), so ``counts`` stays exact.
        """
        task = obs.task
        zero = torch.zeros_like(task)
        if not obs.sparse:
            return ObsBatch(task=task, symbol=zero, features=torch.cat([obs.features, self.sketch_code[task]], 1))
        batch, width = obs.active_indices.shape
        length = self.sketch_index.shape[1]
        indices = torch.zeros(batch, width + length, dtype=torch.int64)
        values = torch.zeros(batch, width + length, dtype=torch.float32)
        indices[:, :width] = obs.active_indices
        values[:, :width] = obs.active_values
        if obs.active_counts is None:
            start = torch.full((batch,), width, dtype=torch.int64)
        else:
            start = obs.active_counts.to(torch.int64)
        where = start.unsqueeze(1) + torch.arange(length)
        indices.scatter_(1, where, self.sketch_index[task])
        values.scatter_(1, where, self.sketch_value[task])
        counts = (start + self.sketch_lengths[task]).to(torch.int32)
        return ObsBatch(task=task, symbol=zero, active_indices=indices, active_values=values,
                        active_counts=counts)

    def forward_policy(self, obs: ObsBatch) -> torch.Tensor:
        return self.policy(obs)

    def value(self, obs: ObsBatch) -> torch.Tensor:
        return self.critic(self.policy_input(obs) if self.critic_reads_sketch else obs)

    def ac_gradients(self, obs: ObsBatch, action: torch.Tensor, returns: torch.Tensor, actor_mask: torch.Tensor,
                     **coefs: Any) -> tuple[dict[str, float], dict[torch.Tensor, torch.Tensor]]:
        """The actor-critic losses and gradients in one kernel over the written-out policy input
        (``--learner fused``; the critic reads the features alone, or all of it when it reads the sketch)."""
        if self.critic_reads_sketch:
            return ac_gradients(self.policy, self.critic, self.policy_input(obs), action, returns, actor_mask,
                                **coefs)
        if obs.sparse:
            k = obs.active_indices.shape[1]
            raw = (obs.active_counts.numpy() if obs.active_counts is not None
                   else np.full(len(obs), k, np.int32))
        else:
            raw = np.full(len(obs), self.info.feature_size, np.int32)
        return ac_gradients(self.policy, self.critic, self.policy_input(obs), action, returns, actor_mask,
                            critic_counts=raw, **coefs)

    def sampler_forward(self, fused: bool = False) -> SamplerForward:
        """The sampler's forward + draw over these weights (:mod:`sketchrl.agents.sampler_forward`)."""
        return SamplerForward(self.policy, per_symbol=False, fused=fused, feature_size=self.info.feature_size)
