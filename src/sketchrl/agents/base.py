"""The contract every agent implements and the observation batch.

An agent is a ``torch.nn.Module`` built from ``(SpecInfo, AgentConfig)``. The
sampler and the learner talk to it only through

* :meth:`Agent.forward_policy` -- the parameters of its action distribution;
* :attr:`Agent.policy_output` -- the :class:`~sketchrl.agents.policy.PolicyOutput`
  that samples, scores and converts those actions;
* :meth:`Agent.value` -- the critic's estimate of the return;

all on an :class:`ObsBatch`. Agents never see an environment.

What an agent needs from the sketch layer it declares with class attributes
that the trainer reads when it builds the environments:

* ``collapse_sketches`` -- True: every task's sketch is one symbol, the task
  itself (the independent baseline: one policy per task);
* ``max_subtask_steps`` -- the subtask cap the agent wants (None: the config's);
* ``accepts_sparse`` -- True: the agent can read sparse features
  (``ObsBatch.active_indices``/``active_values``); the sampler then uses them
  whenever the world offers them (``world.max_active > 0``).

* ``action_kind`` -- ``discrete`` or ``continuous`` (the kind of world it acts in).

Agents register by name in :mod:`sketchrl.agents.registry`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import torch
from torch import nn

from sketchrl.agents.config import AgentConfig
from sketchrl.agents.policy import PolicyOutput

if TYPE_CHECKING:
    from sketchrl.sketch import SketchVecEnv


@dataclass(frozen=True)
class SpecInfo:
    """What an agent may know about the world and its sketches (numbers, not envs)."""

    num_tasks: int
    #: symbols of the sketch layer (= tasks when sketches are collapsed)
    num_symbols: int
    feature_size: int
    #: the world's actions + STOP (STOP is the last index)
    num_actions: int
    #: (num_tasks, max_len) int32, symbol index per sketch step, -1 past the end
    sketch_table: np.ndarray
    #: (num_tasks,) int32
    sketch_lengths: np.ndarray
    task_names: tuple[str, ...]
    symbol_names: tuple[str, ...]
    #: the most active (non-zero) features per row the world reports; 0 = dense only
    max_active: int = 0

    @property
    def stop_action(self) -> int:
        return self.num_actions - 1

    @classmethod
    def from_env(cls, env: SketchVecEnv) -> SpecInfo:
        world = env.world
        return cls(
            num_tasks=env.num_tasks,
            num_symbols=env.num_symbols,
            feature_size=int(world.feature_size),
            num_actions=env.num_actions,
            sketch_table=env.sketch_table.copy(),
            sketch_lengths=env.sketch_lengths.copy(),
            task_names=tuple(env.spec.task_names),
            symbol_names=tuple(env.symbol_names),
            max_active=int(getattr(world, "max_active", 0) or 0),
        )


@dataclass
class ObsBatch:
    """A batch of B observations, as torch tensors (CPU).

    Exactly one of the two feature forms is set:

    * dense: ``features`` float32 (B, F);
    * sparse: ``active_indices`` int32 or int64 (B, K), ``active_values``
      float32 (B, K) and optionally ``active_counts`` int32 (B,): row b's
      features are ``values[b, k]`` at ``indices[b, k]`` for ``k < counts[b]``;
      padding entries have value 0 and index 0, so reading all K slots gives
      the same result (``counts`` only saves work). :func:`sketchrl.agents.sparse.sparse_linear`
      computes ``features @ W`` from them.

    ``task`` and ``symbol`` are int64 (B,): the task index and the current
    subtask symbol of each row.
    """

    task: torch.Tensor
    symbol: torch.Tensor
    features: torch.Tensor | None = None
    active_indices: torch.Tensor | None = None
    active_values: torch.Tensor | None = None
    active_counts: torch.Tensor | None = None

    def __post_init__(self) -> None:
        if (self.features is None) == (self.active_indices is None):
            raise ValueError("ObsBatch needs either dense features or sparse active_indices/values")
        if self.active_indices is not None and self.active_values is None:
            raise ValueError("ObsBatch: active_indices given without active_values")

    @property
    def sparse(self) -> bool:
        return self.active_indices is not None

    def __len__(self) -> int:
        return int(self.task.shape[0])

    def select(self, rows: torch.Tensor) -> ObsBatch:
        """The rows ``rows`` (an index tensor) of this batch."""
        def pick(x: torch.Tensor | None) -> torch.Tensor | None:
            return None if x is None else x[rows]
        return ObsBatch(self.task[rows], self.symbol[rows], pick(self.features), pick(self.active_indices),
                        pick(self.active_values), pick(self.active_counts))

    def dense_features(self, feature_size: int) -> torch.Tensor:
        """The features as a dense (B, F) tensor (scattering sparse rows if needed)."""
        if self.features is not None:
            return self.features
        out = torch.zeros(len(self), feature_size, dtype=torch.float32)
        out.scatter_add_(1, self.active_indices.long(), self.active_values)
        return out


class Agent(nn.Module):
    """Base class of agents: a policy over world actions + STOP, and a critic.

    Subclasses set ``name`` and ``action_kind``, set :attr:`policy_output` in
    their constructor and implement :meth:`forward_policy` and :meth:`value`.
    """

    name: ClassVar[str] = ""
    action_kind: ClassVar[str] = "discrete"
    collapse_sketches: ClassVar[bool] = False
    max_subtask_steps: ClassVar[int | None] = None
    accepts_sparse: ClassVar[bool] = False
    policy_output: PolicyOutput

    def __init__(self, info: SpecInfo, config: AgentConfig):
        super().__init__()
        if not isinstance(config, AgentConfig):
            raise TypeError(f"{type(self).__name__} takes an AgentConfig, got {type(config).__name__} "
                            f"(TrainConfig.agent_config() makes one)")
        self.info = info
        self.config = config

    def forward_policy(self, obs: ObsBatch) -> torch.Tensor:
        """Distribution parameters (B, ...) read by :attr:`policy_output`."""
        raise NotImplementedError

    def value(self, obs: ObsBatch) -> torch.Tensor:
        """The critic's value estimate (B,) of the return from each row."""
        raise NotImplementedError

    def observe(self, obs: ObsBatch) -> None:
        """Called by the learner with each batch before its update (running statistics; default: nothing)."""
