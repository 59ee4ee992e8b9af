"""The modular sketch agent (docs/paper.md section 6): one subpolicy per sketch symbol.

Each subpolicy is an MLP with one hidden layer of ``hidden`` ReLU units whose
logits cover the world's actions + STOP (STOP bias starting at ``stop_bias``).
The critic is per task (see :mod:`sketchrl.agents.critic`).

All subpolicies are evaluated in one batched pass, whatever mix of subtasks the
rows are in, with no per-row Python loop:

* first layer, sparse features: one sparse product over (symbol, feature)
  pairs -- the weight is the stack of every symbol's first layer, (S*F, H), and
  row b reads rows ``symbol[b]*F + index`` (:mod:`sketchrl.agents.sparse`);
* first layer, dense features: rows grouped by symbol, one matmul per symbol
  present (a loop over symbols, never over rows);
* second layer: ``h @ W2`` for all symbols at once (H x S*A is small), then the
  row's own symbol's logits are gathered.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn

from sketchrl.agents.ac_gradient import ac_gradients
from sketchrl.agents.base import Agent, ObsBatch, SpecInfo
from sketchrl.agents.config import INITS, AgentConfig
from sketchrl.agents.critic import Critic, critic_seed, unit_scaling_bound
from sketchrl.agents.policy import CategoricalStop
from sketchrl.agents.sampler_forward import SamplerForward
from sketchrl.agents.sparse import sparse_linear


def init_bounds(init: str, fan_in_1: int, fan_in_2: int) -> tuple[float, float, float]:
    """``(bound of layer 1, bound of layer 2, bias scale)`` of a uniform initialisation.

    ``torch``: nn.Linear's U(+-1/sqrt(fan_in)) for weights and biases.
    ``unit-scaling``: the authors' U(+-1.43 sqrt(3/fan_in)) weights and zero
    biases, about 2.5x larger weights, so the initial policy is less uniform.
    """
    if init == "torch":
        return 1.0 / math.sqrt(fan_in_1), 1.0 / math.sqrt(fan_in_2), 1.0
    if init == "unit-scaling":
        return unit_scaling_bound(fan_in_1), unit_scaling_bound(fan_in_2), 0.0
    raise ValueError(f"unknown init {init!r}; choose from {', '.join(INITS)}")


class SymbolMLPs(nn.Module):
    """S independent MLPs (F -> H ReLU -> A), evaluated together for rows of mixed symbols."""

    def __init__(self, num_symbols: int, feature_size: int, hidden: int, num_actions: int,
                 stop_bias: float, generator: torch.Generator, init: str = "torch"):
        super().__init__()
        s, f, h, a = num_symbols, feature_size, hidden, num_actions
        self.num_symbols, self.feature_size, self.hidden, self.num_actions = s, f, h, a
        b1, b2, bias_scale = init_bounds(init, f, h)
        self.w1 = nn.Parameter((torch.rand(s * f, h, generator=generator) * 2 - 1) * b1)
        self.b1 = nn.Parameter((torch.rand(s, h, generator=generator) * 2 - 1) * b1 * bias_scale)
        self.w2 = nn.Parameter((torch.rand(h, s * a, generator=generator) * 2 - 1) * b2)
        bias2 = (torch.rand(s, a, generator=generator) * 2 - 1) * b2 * bias_scale
        bias2[:, a - 1] = stop_bias
        self.b2 = nn.Parameter(bias2)

    def hidden_layer(self, obs: ObsBatch) -> torch.Tensor:
        sym = obs.symbol
        if obs.sparse:
            pre = sparse_linear(self.w1, obs.active_indices, obs.active_values, obs.active_counts,
                                sym * self.feature_size, sparse_grad=True)
            return torch.relu(pre + self.b1[sym])
        x = obs.features
        w1 = self.w1.view(self.num_symbols, self.feature_size, self.hidden)
        present = torch.unique(sym)
        if present.numel() == 1:
            s = int(present[0])
            return torch.relu(x @ w1[s] + self.b1[s])
        pre = x.new_empty(x.shape[0], self.hidden)
        for s in present.tolist():
            rows = (sym == s).nonzero(as_tuple=True)[0]
            pre = pre.index_copy(0, rows, x.index_select(0, rows) @ w1[s])
        return torch.relu(pre + self.b1[sym])

    def forward(self, obs: ObsBatch) -> torch.Tensor:
        h = self.hidden_layer(obs)
        every = (h @ self.w2).view(-1, self.num_symbols, self.num_actions)
        index = obs.symbol.view(-1, 1, 1).expand(-1, 1, self.num_actions)
        return every.gather(1, index).squeeze(1) + self.b2[obs.symbol]


class ModularAgent(Agent):
    """Subpolicies keyed by sketch symbol, critics keyed by task."""

    name = "modular"
    accepts_sparse = True

    def __init__(self, info: SpecInfo, config: AgentConfig):
        super().__init__(info, config)
        self.policy_output = CategoricalStop()
        gen = torch.Generator().manual_seed(int(config.seed))
        self.policies = SymbolMLPs(info.num_symbols, info.feature_size, config.hidden,
                                   info.num_actions, config.stop_bias, gen, config.init)
        self.critic = Critic(config.critic, info.num_tasks, info.feature_size, seed=critic_seed(config.seed),
                             init=config.critic_init)

    def forward_policy(self, obs: ObsBatch) -> torch.Tensor:
        return self.policies(obs)

    def value(self, obs: ObsBatch) -> torch.Tensor:
        return self.critic(obs)

    def ac_gradients(self, obs: ObsBatch, action: torch.Tensor, returns: torch.Tensor, actor_mask: torch.Tensor,
                     **coefs: Any) -> tuple[dict[str, float], dict[torch.Tensor, torch.Tensor]]:
        """The actor-critic losses and gradients in one kernel (``--learner fused``; :mod:`sketchrl.agents.ac_gradient`)."""
        return ac_gradients(self.policies, self.critic, obs, action, returns, actor_mask, **coefs)

    def sampler_forward(self, fused: bool = False) -> SamplerForward:
        """The sampler's forward + draw over these weights (:mod:`sketchrl.agents.sampler_forward`)."""
        return SamplerForward(self.policies, per_symbol=True, fused=fused, feature_size=self.info.feature_size)
