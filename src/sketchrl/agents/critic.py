"""Critics (baselines) shared by every agent: ``--critic {state+task,state,task,none}``.

* ``state+task``: per task, a linear function of the features (the paper's);
* ``state``: one linear function of the features shared by all tasks;
* ``task``: one scalar per task;
* ``none``: one scalar;
* ``mlp``: a shared two-layer tanh MLP of the features with one output per
  task (the usual critic of continuous-control policy gradients: the value
  of an ant's state is not linear in its features). Its hidden layers start
  random (seeded), its output layer at zero.

All start at zero output by default (``init="zeros"``). ``init="unit-scaling"``
starts the linear weights of ``state+task`` and ``state`` as the authors' code
did: U(+-1.43 sqrt(3 / fan_in)) over the critic's input, biases zero, so the
first baselines are random values of order 0.3-0.5 (on the maze) rather than 0;
the scalar kinds start at 0 either way, as theirs did. Sparse observations are
read with one sparse product over (task, feature) pairs, so no dense feature
matrix is ever built.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn
from torch.nn.utils import skip_init

from sketchrl.agents.base import ObsBatch
from sketchrl.agents.config import CRITIC_INITS, CRITIC_KINDS
from sketchrl.agents.sparse import sparse_linear

#: the kinds with one value head per task
PER_TASK_KINDS = ("state+task", "task", "mlp")
#: the kinds with a linear weight over the features (the ones ``init="unit-scaling"`` draws)
LINEAR_KINDS = ("state+task", "state")
#: the stream the critic's initial weights come from (beside the policy's, which takes the seed itself)
CRITIC_STREAM = 11
#: the authors' TensorFlow ``uniform_unit_scaling_initializer(factor=1.43)``
UNIT_SCALING_FACTOR = 1.43


def unit_scaling_bound(fan_in: int) -> float:
    """The half-width of the authors' unit-scaling uniform draw over ``fan_in`` inputs."""
    return UNIT_SCALING_FACTOR * math.sqrt(3.0 / fan_in)


def unit_scaling_uniform(shape: tuple[int, ...], fan_in: int, seed: int,
                         dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """A float32 tensor drawn U(+-:func:`unit_scaling_bound`) from its own generator seeded by ``seed``
    (``dtype``: the precision of the uniform draw, before the cast)."""
    gen = torch.Generator().manual_seed(int(seed))
    return (torch.rand(shape, generator=gen, dtype=dtype) * 2 - 1).float() * unit_scaling_bound(fan_in)


def critic_seed(seed: int) -> int:
    """The seed of a critic's initial weights, drawn from the run's seed on its own stream."""
    return int(np.random.SeedSequence([int(seed), CRITIC_STREAM]).generate_state(1)[0])


class Critic(nn.Module):
    """V(s, task) of one of :data:`~sketchrl.agents.config.CRITIC_KINDS`; ``forward(obs) -> (B,)``."""

    def __init__(self, kind: str, num_tasks: int, feature_size: int, hidden: int = 64, seed: int = 0,
                 init: str = "zeros"):
        super().__init__()
        if kind not in CRITIC_KINDS:
            raise ValueError(f"unknown critic {kind!r}; choose from {', '.join(CRITIC_KINDS)}")
        if init not in CRITIC_INITS:
            raise ValueError(f"unknown critic init {init!r}; choose from {', '.join(CRITIC_INITS)}")
        if init != "zeros" and kind == "mlp":
            raise ValueError("critic init 'unit-scaling' is for the linear critics (state+task, state); "
                             "the mlp critic draws its own hidden layers")
        self.kind = kind
        self.num_tasks = num_tasks
        self.feature_size = feature_size
        self.per_task = kind in PER_TASK_KINDS
        heads = num_tasks if self.per_task else 1
        self.bias = nn.Parameter(torch.zeros(heads))
        self.torso: nn.Sequential | None = None
        if kind == "mlp":
            gen = torch.Generator().manual_seed(int(seed))
            layers = []
            for fan_in in (feature_size, hidden):
                bound = fan_in ** -0.5
                layer = skip_init(nn.Linear, fan_in, hidden)  # no draw from torch's global generator
                with torch.no_grad():
                    layer.weight.copy_((torch.rand(hidden, fan_in, generator=gen) * 2 - 1) * bound)
                    layer.bias.zero_()
                layers += [layer, nn.Tanh()]
            self.torso = nn.Sequential(*layers)
            self.weight = nn.Parameter(torch.zeros(hidden, heads))
        elif kind in LINEAR_KINDS:
            self.weight = nn.Parameter(torch.zeros(heads * feature_size, 1))
            if init == "unit-scaling":
                with torch.no_grad():
                    self.weight.copy_(unit_scaling_uniform(tuple(self.weight.shape), feature_size, seed))
        else:
            self.register_parameter("weight", None)

    def forward(self, obs: ObsBatch) -> torch.Tensor:
        head = obs.task if self.per_task else torch.zeros_like(obs.task)
        value = self.bias[head]
        if self.torso is not None:
            out = self.torso(obs.dense_features(self.feature_size)) @ self.weight
            return value + out.gather(1, head.view(-1, 1)).squeeze(1)
        if self.weight is None:
            return value
        if obs.sparse:
            lin = sparse_linear(self.weight, obs.active_indices, obs.active_values, obs.active_counts,
                                head * self.feature_size)
            return value + lin.squeeze(1)
        w = self.weight.view(-1, self.feature_size)
        if w.shape[0] == 1:
            return value + obs.features @ w[0]
        return value + (obs.features * w[head]).sum(1)
