"""``features @ W`` for sparse feature rows, with a row offset per row (numba kernels).

Row b's features are ``values[b, k]`` at ``indices[b, k]`` for ``k < counts[b]``;
the product reads weight rows ``offset[b] + indices[b, k]``. With ``offset =
symbol * F`` one call evaluates every symbol's first layer from one stacked
weight (S*F, H); with ``offset = task * F`` it is a per-task linear critic.

Measured on craft (2000 rows, ~30 of 147 padded slots active, H = 128):
``torch.nn.functional.embedding_bag`` with ``per_sample_weights`` takes ~8 ms
forward and ~250 ms backward on 2 threads, the dense per-symbol matmuls ~10 ms;
these loops, which skip the padding, take a few ms both ways.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import torch


@nb.njit(cache=True)
def _forward(indices, values, counts, offset, weight, out):
    hidden = out.shape[1]
    for b in range(out.shape[0]):
        row = out[b]
        row[:] = 0.0
        base = offset[b]
        for k in range(counts[b]):
            v = values[b, k]
            w = weight[base + indices[b, k]]
            for h in range(hidden):
                row[h] += v * w[h]


@nb.njit(cache=True)
def _backward(indices, values, counts, offset, grad_out, grad_weight):
    hidden = grad_out.shape[1]
    for b in range(grad_out.shape[0]):
        g = grad_out[b]
        base = offset[b]
        for k in range(counts[b]):
            v = values[b, k]
            gw = grad_weight[base + indices[b, k]]
            for h in range(hidden):
                gw[h] += v * g[h]


class _SparseLinear(torch.autograd.Function):
    @staticmethod
    def forward(ctx, weight, indices, values, counts, offset):  # type: ignore[override]
        out = torch.empty(indices.shape[0], weight.shape[1], dtype=weight.dtype)
        _forward(indices.numpy(), values.numpy(), counts.numpy(), offset.numpy(),
                 weight.detach().numpy(), out.numpy())
        ctx.save_for_backward(indices, values, counts, offset)
        ctx.weight_shape = weight.shape
        return out

    @staticmethod
    def backward(ctx, grad_out):  # type: ignore[override]
        indices, values, counts, offset = ctx.saved_tensors
        grad_weight = torch.zeros(ctx.weight_shape, dtype=grad_out.dtype)
        _backward(indices.numpy(), values.numpy(), counts.numpy(), offset.numpy(),
                  grad_out.contiguous().numpy(), grad_weight.numpy())
        return grad_weight, None, None, None, None


def sparse_linear(weight: torch.Tensor, indices: torch.Tensor, values: torch.Tensor,
                  counts: torch.Tensor | None, offset: torch.Tensor) -> torch.Tensor:
    """(B, H): row b = sum_k values[b, k] * weight[offset[b] + indices[b, k]] over k < counts[b].

    ``weight`` float32 (R, H) (gradients flow to it); ``indices`` int32/int64 (B, K);
    ``values`` float32 (B, K); ``counts`` int32 (B,) or None (all K slots);
    ``offset`` int64 (B,).
    """
    if counts is None:
        counts = torch.full((indices.shape[0],), indices.shape[1], dtype=torch.int32)
    return _SparseLinear.apply(weight, indices.contiguous(), values.contiguous(),
                               counts.contiguous(), offset.contiguous())


def dense_to_sparse(features: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(indices int32, values float32, counts int32)`` of dense rows (for tests and tools)."""
    counts = (features != 0).sum(1).astype(np.int32)
    k = max(int(counts.max()) if len(counts) else 0, 1)
    indices = np.zeros((features.shape[0], k), np.int32)
    values = np.zeros((features.shape[0], k), np.float32)
    for b in range(features.shape[0]):
        nz = np.flatnonzero(features[b])
        indices[b, :len(nz)] = nz
        values[b, :len(nz)] = features[b, nz]
    return indices, values, counts
