"""The joint baseline for continuous worlds (the cliff): one Gaussian + STOP policy told the whole sketch.

The continuous counterpart of :mod:`sketchrl.agents.joint`: a single actor
shared by every task whose input is the world's features followed by the
one-hot of the task's whole sketch (``max_sketch_length`` x ``num_symbols``
slots, :func:`~sketchrl.agents.joint.sketch_onehot`). The actor is the modular
continuous agent's network (:class:`~sketchrl.agents.continuous.GaussianSymbolPolicies`:
``F + C -> hidden tanh -> A means + STOP logit``, a learned state-independent
log standard deviation per torque) with a single "symbol", so the two agents
differ only in what selects the parameters: the sketch symbol (modular) or the
sketch one-hot in the input (joint). Like the discrete joint agent it is not
told the sketch pointer. The critic is the shared per-task one.
"""

from __future__ import annotations

import torch

from sketchrl.agents.base import Agent, ObsBatch, SpecInfo
from sketchrl.agents.config import AgentConfig
from sketchrl.agents.continuous import (
    GaussianSymbolPolicies,
    NormalisedInput,
    control_count,
    gaussian_head,
)
from sketchrl.agents.joint import joint_sketch_code


class GaussianJointAgent(NormalisedInput, Agent):
    """One Gaussian + STOP actor over ``features ++ sketch one-hot``; critics keyed by task."""

    name = "joint"
    action_kind = "continuous"

    def __init__(self, info: SpecInfo, config: AgentConfig, num_controls: int | None = None):
        super().__init__(info, config)
        self.num_controls = a = control_count(info, num_controls)
        self.policy_output = gaussian_head(a, config)
        code = torch.from_numpy(joint_sketch_code(info, config))
        self.register_buffer("sketch_code", code, persistent=False)
        self.input_size = info.feature_size + code.shape[1]
        gen = torch.Generator().manual_seed(int(config.seed))
        self.policy = GaussianSymbolPolicies(1, self.input_size, config.hidden, a, config.stop_bias, gen)
        self.critic = self._setup_input(info, config)

    def policy_input(self, obs: ObsBatch) -> torch.Tensor:
        """The actor's input rows: dense features ++ the one-hot of the row's task's sketch."""
        return torch.cat([self.features(obs), self.sketch_code[obs.task]], dim=1)

    def forward_policy(self, obs: ObsBatch) -> torch.Tensor:
        return self.policy(self.policy_input(obs), torch.zeros_like(obs.task))

    def value(self, obs: ObsBatch) -> torch.Tensor:
        return self.critic(self.critic_input(obs))
