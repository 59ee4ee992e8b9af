"""Twin soft Q-functions over a continuous agent's hybrid action (torques + STOP), for ``--update sac``.

A sketch step's action is either STOP (the subtask ends; the world does not
move) or torques. Both are one input here: ``Q(s, a)`` with ``a`` encoded as
``[control * (1 - stop) | stop]``, so ``Q(s, STOP)`` is the same network at
``[0 .. 0 | 1]``. The state is what the modular agent's critic and subpolicy
see together: the (normalised) features, the one-hot of the current sketch
symbol and the one-hot of the task. Two independent MLPs (``in -> hidden ReLU
-> hidden ReLU -> 1``) give the clipped double-Q estimate ``min(Q1, Q2)``
(Fujimoto et al. 2018, as in Haarnoja et al.'s SAC).
"""

from __future__ import annotations

import torch
from torch import nn

#: hidden units of each of the two layers of each Q-network (128, not the usual 256: on one CPU core a
#: gradient step costs 9 ms at 128 and 17 ms at 256, batch 256; benchmarks/RESULTS.md)
Q_HIDDEN = 128


def _mlp(inputs: int, hidden: int, generator: torch.Generator) -> nn.Sequential:
    layers = [nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1)]
    net = nn.Sequential(*layers)
    with torch.no_grad():
        for layer in net:
            if isinstance(layer, nn.Linear):
                bound = layer.in_features ** -0.5  # nn.Linear's default bounds, drawn from our generator
                layer.weight.uniform_(-bound, bound, generator=generator)
                layer.bias.uniform_(-bound, bound, generator=generator)
    return net


class TwinSoftQ(nn.Module):
    """Two Q-networks over ``features ++ onehot(symbol) ++ onehot(task) ++ [control | stop]``."""

    def __init__(self, feature_size: int, num_symbols: int, num_tasks: int, num_controls: int,
                 generator: torch.Generator, hidden: int = Q_HIDDEN):
        super().__init__()
        self.num_symbols, self.num_tasks, self.num_controls = num_symbols, num_tasks, num_controls
        inputs = feature_size + num_symbols + num_tasks + num_controls + 1
        self.q1 = _mlp(inputs, hidden, generator)
        self.q2 = _mlp(inputs, hidden, generator)

    def state_input(self, features: torch.Tensor, symbol: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        """The state part of the input rows (B, F + S + T)."""
        return torch.cat([features, nn.functional.one_hot(symbol, self.num_symbols).to(features.dtype),
                          nn.functional.one_hot(task, self.num_tasks).to(features.dtype)], dim=1)

    @staticmethod
    def action_input(control: torch.Tensor, stop: torch.Tensor) -> torch.Tensor:
        """``[control * (1 - stop) | stop]`` (B, A + 1): a STOP's torques are never applied, so they are zeroed."""
        s = stop.to(control.dtype).view(-1, 1)
        return torch.cat([control * (1 - s), s], dim=1)

    def forward(self, state: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(Q1, Q2)``, each (B,), of state rows and encoded action rows."""
        x = torch.cat([state, action], dim=1)
        return self.q1(x).squeeze(1), self.q2(x).squeeze(1)

    def min_q(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        q1, q2 = self(state, action)
        return torch.minimum(q1, q2)
