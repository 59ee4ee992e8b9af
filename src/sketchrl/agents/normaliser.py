"""Running observation normalisation for the continuous agents (``--obs-norm``).

The cliff's 46 features mix scales: heights and offsets of a metre, unit
vectors, hinge velocities of several radians per second, distances of up to
ten metres. A tanh layer fed raw features saturates on the large ones and
barely sees the small ones; normalising each feature by a running mean and
standard deviation, the usual practice for MuJoCo locomotion with policy
gradients, puts them on one scale. The statistics are buffers of the agent,
so checkpoints carry them and ``--resume`` continues exactly; they are updated
from each learner batch (:meth:`sketchrl.agents.base.Agent.observe`), in
float64 by Chan et al.'s pairwise formula, so the result does not depend on
how the rows were split into batches beyond their order.
"""

from __future__ import annotations

import torch
from torch import nn

#: normalised features are clipped to +-this
CLIP = 10.0
EPS = 1e-8


class RunningNormaliser(nn.Module):
    """``clip((x - mean) / sqrt(var + eps))`` per feature, the moments running over every row seen."""

    def __init__(self, size: int):
        super().__init__()
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(size, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Fold the rows of ``x`` (B, size) into the moments."""
        n = x.shape[0]
        if n == 0:
            return
        x = x.double()
        mean_b = x.mean(0)
        m2_b = ((x - mean_b) ** 2).sum(0)
        total = self.count + n
        delta = mean_b - self.mean
        self.mean += delta * (n / total)
        self.m2 += m2_b + delta * delta * (self.count * n / total)
        self.count.copy_(total)

    @property
    def var(self) -> torch.Tensor:
        """Population variance (ones before any row)."""
        if self.count < 1:
            return torch.ones_like(self.mean)
        return self.m2 / self.count

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.count < 1:  # nothing seen yet: the identity, unclipped
            return x
        scale = torch.rsqrt(self.var + EPS).to(x.dtype)
        return ((x - self.mean.to(x.dtype)) * scale).clamp(-CLIP, CLIP)
