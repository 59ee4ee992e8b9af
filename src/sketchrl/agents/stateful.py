"""Agents that remember something per environment copy between steps.

The option-critic agent keeps the option each copy is running and the Q
automaton keeps each copy's sketch position; neither fits ``forward_policy(obs)
-> distribution parameters``, because the action depends on that memory. A
:class:`StatefulAgent` instead acts through :meth:`StatefulAgent.act`, and the
code that steps environments (the sampler, evaluation, rendering) tells it
about episode starts and step outcomes through three hooks:

* :meth:`reset_memory` -- ``n`` copies, every one starting a new episode;
* :meth:`begin_episodes` -- new episodes start in the copies where ``mask`` is true;
* :meth:`after_step` -- the env executed ``action`` (``forced``: the sketch layer forced STOP).

:meth:`act` also fills :attr:`record`, ``(n, record_width)`` int64: what the
agent decided at this step (e.g. the option in effect); the sampler stores it
per transition as ``Batch.record`` for the agent's learner. Memory is never
checkpointed: episodes never cross a round boundary, and every round starts
with :meth:`reset_memory`.

``update_rule`` names the learner that trains the agent
(:mod:`sketchrl.training.offpolicy` maps it to a class); agents never import
the training layer.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import torch

from sketchrl.agents.base import Agent, ObsBatch


class StatefulAgent(Agent):
    """Base class of agents with per-copy memory (see the module docstring)."""

    #: columns of :attr:`record`
    record_columns: ClassVar[tuple[str, ...]] = ()
    #: the learner that trains this agent (a key of ``sketchrl.training.offpolicy.LEARNERS``)
    update_rule: ClassVar[str] = ""

    def __init__(self, info, config):
        super().__init__(info, config)
        self.record = np.zeros((0, len(self.record_columns)), np.int64)

    @property
    def record_width(self) -> int:
        return len(self.record_columns)

    def reset_memory(self, n: int) -> None:
        """Forget everything: ``n`` copies, all at the start of an episode."""
        raise NotImplementedError

    def begin_episodes(self, mask: np.ndarray) -> None:
        """New episodes start in the copies where ``mask`` (bool (n,)) is true."""
        raise NotImplementedError

    def act(self, obs: ObsBatch, generator: torch.Generator, greedy: bool = False) -> torch.Tensor:
        """One action per copy (int64 (n,), STOP = the last index); fills :attr:`record`."""
        raise NotImplementedError

    def after_step(self, action: np.ndarray, forced: np.ndarray) -> None:
        """The env executed ``action`` (n,); ``forced`` (n,) marks STOPs forced by the subtask cap."""

    def forward_policy(self, obs: ObsBatch) -> torch.Tensor:
        raise TypeError(f"agent {self.name!r} acts through act() (its action depends on per-copy memory); "
                        "drive it with the sampler or sketchrl.training.evaluate")


def reset_memory(agent: Agent, n: int) -> None:
    """:meth:`StatefulAgent.reset_memory` if ``agent`` has memory, else nothing."""
    if isinstance(agent, StatefulAgent):
        agent.reset_memory(n)


def begin_episodes(agent: Agent, mask: np.ndarray) -> None:
    """:meth:`StatefulAgent.begin_episodes` if ``agent`` has memory, else nothing."""
    if isinstance(agent, StatefulAgent):
        agent.begin_episodes(mask)


def after_step(agent: Agent, action: np.ndarray, forced: np.ndarray) -> None:
    """:meth:`StatefulAgent.after_step` if ``agent`` has memory, else nothing."""
    if isinstance(agent, StatefulAgent):
        agent.after_step(action, forced)


def epsilon_greedy(values: torch.Tensor, allowed: torch.Tensor | None, epsilon: float,
                   generator: torch.Generator, random_allowed: torch.Tensor | None = None) -> torch.Tensor:
    """Per row: with probability ``epsilon`` a uniform allowed column, else the best allowed one.

    ``values`` (n, C); ``allowed`` bool (n, C) or None (all). ``random_allowed``
    (default: ``allowed``) narrows the columns the random draw picks from (the
    greedy pick still spans ``allowed``); a row where it allows none draws from
    ``allowed``. Draws exactly two uniforms per row from ``generator`` whatever
    the outcome, so the stream's position does not depend on the values.
    """
    n, c = values.shape
    if allowed is None:
        allowed = torch.ones(n, c, dtype=torch.bool)
    best = values.masked_fill(~allowed, float("-inf")).argmax(1)
    u = torch.rand(n, generator=generator)
    pick = torch.rand(n, generator=generator)
    pool = allowed if random_allowed is None else _random_pool(allowed, random_allowed)
    count = pool.sum(1)
    k = torch.clamp((pick * count).long(), max=c - 1)  # the k-th column of the pool
    rank = pool.long().cumsum(1) - 1
    hit = pool & (rank == k.view(-1, 1))
    random = hit.long().argmax(1)
    return torch.where(u < epsilon, random, best)


def _random_pool(allowed: torch.Tensor, random_allowed: torch.Tensor) -> torch.Tensor:
    pool = allowed & random_allowed
    return torch.where(pool.any(1, keepdim=True), pool, allowed)


def epsilon_greedy_expectation(values: torch.Tensor, allowed: torch.Tensor | None, epsilon: float,
                               random_allowed: torch.Tensor | None = None) -> torch.Tensor:
    """Per row, the expected value of :func:`epsilon_greedy`'s pick: ``(1 - eps) max + eps mean``.

    The max spans ``allowed``, the mean the random draw's pool (``random_allowed``
    within ``allowed``, as :func:`epsilon_greedy` draws). Ties do not matter: every
    best column has the max's value.
    """
    n, c = values.shape
    if allowed is None:
        allowed = torch.ones(n, c, dtype=torch.bool, device=values.device)
    best = values.masked_fill(~allowed, float("-inf")).max(1).values
    pool = allowed if random_allowed is None else _random_pool(allowed, random_allowed)
    mean = (values * pool).sum(1) / pool.sum(1).clamp(min=1)
    return (1 - epsilon) * best + epsilon * mean
