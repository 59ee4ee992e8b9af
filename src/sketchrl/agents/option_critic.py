"""The option-critic baseline (Bacon, Harb & Precup 2017; docs/paper.md section 7).

No sketches: each task's sketch collapses to one symbol (the sketch layer's
STOP then ends the episode), and the agent's own options structure the
behaviour. Pieces, all over the world's features:

* K options (``AgentConfig.options``: 8 on craft, 4 on maze), each a policy
  MLP over the world's actions (the :class:`~sketchrl.agents.modular.SymbolMLPs`
  of the modular agent, one per option; its STOP logit is masked out: an
  option never ends the episode itself);
* termination functions ``beta_w(s) = sigmoid(linear_w(s))``, one per option,
  bias starting at ``stop_bias`` (-3: options start long, as the authors' STOP
  bias does for their subpolicies);
* per task, a linear Q over options ``Q_Omega(s, c)`` with K + 1 choices: the
  K options and "terminate" (the env's STOP: ends the episode, paying the goal
  reward if the goal holds); terminate is not allowed at an episode's first
  decision, as in the authors' Q-learner over subpolicies;
* the policy over options is epsilon-greedy on ``Q_Omega`` (``epsilon`` is a
  buffer the learner sets from the authors' schedule; it is saved with the
  weights, so ``sketchrl eval`` explores as training last did).

Each step, for every copy running option w: draw termination ~ beta_w(s); if it
terminates (or the episode just began) choose a new option epsilon-greedily;
then draw the option's action. :attr:`record` holds per step ``(choice, prev)``:
the choice in effect (an option, or K = terminate) and the option carried into
this step (-1 at an episode's first step); the learner
(:class:`sketchrl.training.offpolicy.OptionCriticLearner`) needs nothing else.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import torch
from torch import nn

from sketchrl.agents.base import ObsBatch, SpecInfo
from sketchrl.agents.config import AgentConfig
from sketchrl.agents.modular import SymbolMLPs
from sketchrl.agents.policy import CategoricalStop, sample_categorical
from sketchrl.agents.sparse import sparse_linear
from sketchrl.agents.stateful import StatefulAgent, epsilon_greedy, epsilon_greedy_expectation

OPTION_CRITIC_SUBTASK_STEPS = 100
#: Q_Omega's initial weights are U(+-this): small against the rewards (0/1, discounted), unlike the
#: authors' unit-scaling init (about +-0.075 per craft feature, Q values of +-0.2 before any learning)
Q_INIT_BOUND = 1e-3


class FeatureLinear(nn.Module):
    """``groups`` linear maps F -> C over the features; row b uses group ``group[b]``.

    Sparse rows go through :func:`sparse_linear` (weight rows ``group * F + index``),
    dense rows through one matmul over every group then a gather.
    """

    def __init__(self, groups: int, feature_size: int, outputs: int, bias: float = 0.0,
                 bound: float = 0.0, generator: torch.Generator | None = None):
        """Weights U(+-``bound``) from ``generator`` (0: zeros), biases ``bias``."""
        super().__init__()
        self.groups, self.feature_size, self.outputs = groups, feature_size, outputs
        w = torch.zeros(groups * feature_size, outputs)
        if bound > 0:
            w = (torch.rand(groups * feature_size, outputs, generator=generator) * 2 - 1) * bound
        self.weight = nn.Parameter(w)
        self.bias = nn.Parameter(torch.full((groups, outputs), float(bias)))

    def forward(self, obs: ObsBatch, group: torch.Tensor) -> torch.Tensor:
        if obs.sparse:
            out = sparse_linear(self.weight, obs.active_indices, obs.active_values, obs.active_counts,
                                group * self.feature_size)
        else:
            w = self.weight.view(self.groups, self.feature_size, self.outputs)
            every = torch.einsum("bf,gfc->bgc", obs.features, w)
            out = every.gather(1, group.view(-1, 1, 1).expand(-1, 1, self.outputs)).squeeze(1)
        return out + self.bias[group]


class OptionCriticAgent(StatefulAgent):
    """K options with learned terminations, a per-task Q over options + terminate."""

    name = "option-critic"
    collapse_sketches = True
    max_subtask_steps = OPTION_CRITIC_SUBTASK_STEPS
    accepts_sparse = True
    record_columns: ClassVar[tuple[str, ...]] = ("choice", "prev")
    update_rule = "option-critic"

    def __init__(self, info: SpecInfo, config: AgentConfig):
        super().__init__(info, config)
        self.policy_output = CategoricalStop()
        k = self.num_options = int(config.options)
        if k < 1:
            raise ValueError(f"agent config: options must be >= 1, got {k}")
        self.terminate = k  # the choice index of "terminate the episode"
        gen = torch.Generator().manual_seed(int(config.seed))
        self.policies = SymbolMLPs(k, info.feature_size, config.hidden, info.num_actions, 0.0, gen, config.init)
        self.beta = FeatureLinear(1, info.feature_size, k, bias=config.stop_bias)
        # near-zero Q weights (ties broken at random); see docs/baselines-options.md
        self.q = FeatureLinear(info.num_tasks, info.feature_size, k + 1, bound=Q_INIT_BOUND, generator=gen)
        self.register_buffer("epsilon", torch.tensor(0.2))
        self.xi = float(config.oc_xi)
        self.random_terminate = bool(config.oc_random_terminate)
        self.baseline = str(config.oc_baseline)
        self.deliberation_cost = float(config.oc_deliberation_cost)
        self.option = np.zeros(0, np.int64)

    # --- the pieces --------------------------------------------------------------
    def option_logits(self, obs: ObsBatch, option: torch.Tensor) -> torch.Tensor:
        """Logits (B, A + 1) of option ``option[b]``'s policy; STOP masked out."""
        logits = self.policies(ObsBatch(obs.task, option, obs.features, obs.active_indices,
                                        obs.active_values, obs.active_counts))
        return logits.index_fill(1, torch.tensor([self.info.stop_action]), -1e9)  # not -inf: keeps the entropy finite

    def termination(self, obs: ObsBatch) -> torch.Tensor:
        """``beta_w(s)`` (B, K) of every option."""
        return torch.sigmoid(self.beta(obs, torch.zeros_like(obs.task)))

    def q_values(self, obs: ObsBatch, module: FeatureLinear | None = None) -> torch.Tensor:
        """``Q_Omega(s, c)`` (B, K + 1) of the row's task (``module``: e.g. a target copy)."""
        return (module or self.q)(obs, obs.task)

    def value(self, obs: ObsBatch) -> torch.Tensor:
        return self.q_values(obs).max(1).values

    def random_choices(self, n: int) -> torch.Tensor | None:
        """The choices (n, K + 1) epsilon's random draw may pick; None: every allowed one."""
        if self.random_terminate:
            return None
        pool = torch.ones(n, self.num_options + 1, dtype=torch.bool)
        pool[:, self.terminate] = False
        return pool

    def switch_value(self, q: torch.Tensor) -> torch.Tensor:
        """``V_Omega(s)`` (B,) of the termination advantage, from ``q`` (B, K + 1) at states where an option runs.

        ``max``: the max over choices; ``epsilon``: the expected value of the
        epsilon-greedy choice at the current epsilon (the random draw's pool as
        :meth:`act` draws it).
        """
        if self.baseline == "max":
            return q.max(1).values
        return epsilon_greedy_expectation(q, None, float(self.epsilon), self.random_choices(q.shape[0]))

    # --- acting --------------------------------------------------------------------
    def reset_memory(self, n: int) -> None:
        self.option = np.full(n, -1, np.int64)
        self.record = np.zeros((n, 2), np.int64)

    def begin_episodes(self, mask: np.ndarray) -> None:
        self.option[mask] = -1

    @torch.no_grad()
    def act(self, obs: ObsBatch, generator: torch.Generator, greedy: bool = False) -> torch.Tensor:
        n = len(obs)
        if self.option.shape[0] != n:
            self.reset_memory(n)
        prev = torch.from_numpy(self.option.copy())
        running = (prev >= 0) & (prev < self.terminate)  # (terminate: only a retired copy still holds it)
        beta = self.termination(obs).gather(1, prev.clamp(0, self.num_options - 1).view(-1, 1)).squeeze(1)
        u = torch.rand(n, generator=generator)
        stops = beta > 0.5 if greedy else u < beta
        choose = ~running | stops
        allowed = torch.ones(n, self.num_options + 1, dtype=torch.bool)
        allowed[~running, self.terminate] = False  # no "terminate" at the first decision
        eps = 0.0 if greedy else float(self.epsilon)
        chosen = epsilon_greedy(self.q_values(obs), allowed, eps, generator, self.random_choices(n))
        option = torch.where(choose, chosen, prev)
        logits = self.option_logits(obs, option.clamp(max=self.num_options - 1))
        action = logits.argmax(1) if greedy else sample_categorical(logits, generator)
        action = torch.where(option == self.terminate, torch.full_like(action, self.info.stop_action), action)
        self.option = option.numpy().copy()
        self.record = np.stack([self.option, np.where(running.numpy(), prev.numpy(), -1)], 1)
        return action
