"""Continuous subpolicies for the cliff world: a Gaussian over joint torques plus a STOP head.

One subpolicy per sketch symbol (as in :mod:`sketchrl.agents.modular`); each is
an MLP ``F -> hidden tanh -> A + 1`` giving the mean of a diagonal Gaussian over
the A torques and the logit of a Bernoulli STOP, with a learned,
state-independent log standard deviation per symbol and joint. The critic is
the shared per-task one (:mod:`sketchrl.agents.critic`).

Rows of mixed symbols are evaluated together: the first layer of every symbol
at once (``x @ W1`` with W1 of shape (F, S*H)), then each row's own hidden units
and outputs are gathered. :meth:`GaussianModularAgent.forward_policy` returns
the distribution parameters packed as (B, 2A + 1), ``[mean | log_std | stop
logit]``, which :class:`~sketchrl.agents.policy.GaussianStop` reads (sampling,
greedy actions, log-probabilities, entropy).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from sketchrl.agents.base import Agent, ObsBatch, SpecInfo
from sketchrl.agents.config import AgentConfig
from sketchrl.agents.critic import Critic, critic_seed
from sketchrl.agents.normaliser import RunningNormaliser
from sketchrl.agents.policy import GaussianStop, TanhGaussianStop

#: initial log standard deviation of every torque (std 0.61)
INIT_LOG_STD = -0.5
LOG_STD_RANGE = (-5.0, 1.0)


class GaussianSymbolPolicies(nn.Module):
    """S MLPs (F -> H tanh -> A means + 1 STOP logit) and S log-std vectors."""

    def __init__(self, num_symbols: int, feature_size: int, hidden: int, num_controls: int,
                 stop_bias: float, generator: torch.Generator):
        super().__init__()
        s, f, h, a = num_symbols, feature_size, hidden, num_controls
        self.num_symbols, self.feature_size, self.hidden, self.num_controls = s, f, h, a
        b1 = 1.0 / math.sqrt(f)
        self.w1 = nn.Parameter((torch.rand(f, s * h, generator=generator) * 2 - 1) * b1)
        self.b1 = nn.Parameter(torch.zeros(s, h))
        # small output weights: the initial means are close to 0 for every state
        w2 = (torch.rand(h, s, a + 1, generator=generator) * 2 - 1) * (0.01 / math.sqrt(h))
        self.w2 = nn.Parameter(w2.reshape(h, s * (a + 1)))
        b2 = torch.zeros(s, a + 1)
        b2[:, a] = stop_bias
        self.b2 = nn.Parameter(b2)
        self.log_std = nn.Parameter(torch.full((s, a), INIT_LOG_STD))

    def forward(self, features: torch.Tensor, symbol: torch.Tensor) -> torch.Tensor:
        """Packed parameters (B, 2A + 1) of each row's own symbol."""
        b, s, h, a = features.shape[0], self.num_symbols, self.hidden, self.num_controls
        every = torch.tanh((features @ self.w1).view(b, s, h) + self.b1)
        hid = every.gather(1, symbol.view(-1, 1, 1).expand(-1, 1, h)).squeeze(1)
        out = (hid @ self.w2).view(b, s, a + 1)
        out = out.gather(1, symbol.view(-1, 1, 1).expand(-1, 1, a + 1)).squeeze(1) + self.b2[symbol]
        log_std = self.log_std[symbol].clamp(*LOG_STD_RANGE)
        return torch.cat([out[:, :a], log_std, out[:, a:]], dim=1)


def control_count(info: SpecInfo, num_controls: int | None = None) -> int:
    """The torques a continuous agent outputs: ``num_controls``, else the world's actions less STOP (>= 1)."""
    a = num_controls if num_controls is not None else info.num_actions - 1
    if a < 1:
        raise ValueError(f"a continuous agent needs at least one control, got {a}")
    return a


def gaussian_head(num_controls: int, config: AgentConfig) -> GaussianStop:
    """The continuous agents' action distribution: clipped by the world, or tanh-squashed (``config.squash``)."""
    return TanhGaussianStop(num_controls) if config.squash == "tanh" else GaussianStop(num_controls)


class NormalisedInput:
    """The continuous agents' shared input handling: dense features, normalised under ``--obs-norm``."""

    info: SpecInfo
    normaliser: RunningNormaliser | None

    def _setup_input(self, info: SpecInfo, config: AgentConfig) -> Critic:
        """Build the normaliser (when asked for) and return the critic over the same input."""
        self.normaliser = RunningNormaliser(info.feature_size) if config.obs_norm else None
        return Critic(config.critic, info.num_tasks, info.feature_size, hidden=config.hidden,
                      seed=critic_seed(config.seed), init=config.critic_init)

    def features(self, obs: ObsBatch) -> torch.Tensor:
        """Dense (B, F) features, normalised if the agent normalises."""
        x = obs.dense_features(self.info.feature_size)
        return x if self.normaliser is None else self.normaliser(x)

    def critic_input(self, obs: ObsBatch) -> ObsBatch:
        """``obs`` with the features the critic reads."""
        if self.normaliser is None:
            return obs
        return ObsBatch(obs.task, obs.symbol, features=self.features(obs))

    def observe(self, obs: ObsBatch) -> None:
        if self.normaliser is not None:
            self.normaliser.update(obs.dense_features(self.info.feature_size))


class GaussianModularAgent(NormalisedInput, Agent):
    """Gaussian + STOP subpolicies keyed by sketch symbol, critics keyed by task."""

    name = "modular"
    action_kind = "continuous"

    def __init__(self, info: SpecInfo, config: AgentConfig, num_controls: int | None = None):
        super().__init__(info, config)
        self.num_controls = a = control_count(info, num_controls)
        self.policy_output = gaussian_head(a, config)
        gen = torch.Generator().manual_seed(int(config.seed))
        self.policies = GaussianSymbolPolicies(info.num_symbols, info.feature_size, config.hidden,
                                               a, config.stop_bias, gen)
        self.critic = self._setup_input(info, config)

    def forward_policy(self, obs: ObsBatch) -> torch.Tensor:
        return self.policies(self.features(obs), obs.symbol)

    def value(self, obs: ObsBatch) -> torch.Tensor:
        return self.critic(self.critic_input(obs))

