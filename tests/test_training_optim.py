"""LazyRMSprop with sparse row gradients equals torch's dense RMSprop; the clip handles sparse grads."""

from __future__ import annotations

import torch

from sketchrl.agents.sparse import sparse_linear
from sketchrl.training.optim import LazyRMSprop, clip_grad_norm


def make(seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.nn.Parameter(torch.randn(30, 4, generator=g)), torch.nn.Parameter(torch.randn(4, generator=g))


def batches(steps=6):
    g = torch.Generator().manual_seed(1)
    for t in range(steps):
        # rows 0..9 only early, rows 20..29 only late: some rows sit untouched for several steps
        lo = 0 if t < 3 else 20
        idx = torch.randint(lo, lo + 10, (16, 3), generator=g)
        val = torch.rand(16, 3, generator=g)
        yield idx, val, torch.full((16,), 3, dtype=torch.int32), torch.zeros(16, dtype=torch.int64)


def test_lazy_sparse_rmsprop_equals_dense_rmsprop_with_clipping():
    w_a, b_a = make()
    w_b, b_b = make()
    lazy = LazyRMSprop([w_a, b_a], lr=0.01, alpha=0.9, eps=1e-8)
    dense = torch.optim.RMSprop([w_b, b_b], lr=0.01, alpha=0.9, eps=1e-8)
    for idx, val, cnt, off in batches():
        lazy.zero_grad(set_to_none=True)
        dense.zero_grad(set_to_none=True)
        (sparse_linear(w_a, idx, val, cnt, off, sparse_grad=True) + b_a).square().sum().backward()
        (sparse_linear(w_b, idx, val, cnt, off) + b_b).square().sum().backward()
        assert w_a.grad.is_sparse and not w_b.grad.is_sparse
        torch.testing.assert_close(w_a.grad.to_dense(), w_b.grad)
        n_a = clip_grad_norm([w_a, b_a], 1.0)
        n_b = float(torch.nn.utils.clip_grad_norm_([w_b, b_b], 1.0))
        assert abs(n_a - n_b) < 1e-4 * n_b and n_a > 1.0
        lazy.step()
        dense.step()
        torch.testing.assert_close(w_a.detach(), w_b.detach(), rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(b_a.detach(), b_b.detach(), rtol=1e-5, atol=1e-6)
    lazy.settle()
    torch.testing.assert_close(lazy.state[w_a]["square_avg"], dense.state[w_b]["square_avg"], rtol=1e-5, atol=1e-9)
