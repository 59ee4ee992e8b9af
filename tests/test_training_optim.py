"""LazyRMSprop with sparse row gradients equals torch's dense RMSprop; the clip handles sparse grads.

Its numba kernels equal the torch ops they replace (``fused=False``) to float32 rounding.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import torch

from sketchrl.agents import sparse
from sketchrl.agents.sparse import sparse_linear
from sketchrl.training import optim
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


# --- the numba kernels against the torch ops they replace (fused=False) ----------------------------------


def _sparse_grad(shape, rows, g):
    vals = torch.randn(len(rows), *shape[1:], generator=g)
    return torch.sparse_coo_tensor(torch.as_tensor(rows)[None], vals, shape, check_invariants=True)


@contextlib.contextmanager
def _no_torch_ops(monkeypatch):
    """Inside: the torch-op fallbacks fail (the fused optimiser must use its kernels)."""
    def fail(*args):
        raise AssertionError("took the torch-op fallback")
    with monkeypatch.context() as m:
        m.setattr(optim, "_sparse_step_torch", fail)
        m.setattr(optim, "_dense_step_torch", fail)
        yield


@pytest.mark.parametrize(("initial", "eps", "eps_root"), [(0.0, 1e-6, 0.0), (1.0, 1e-6, 0.0), (1.0, 0.0, 1e-10)])
def test_fused_kernels_equal_the_torch_ops(initial, eps, eps_root, monkeypatch):
    """Sparse steps leave rows behind for several steps; then the same weight gets dense gradients (catch-up)."""
    g = torch.Generator().manual_seed(3)
    shapes = [(40, 16), (7, 5), (9,), (12, 1)]
    init = [torch.randn(*s, generator=g) for s in shapes]
    pa = [torch.nn.Parameter(x.clone()) for x in init]
    pb = [torch.nn.Parameter(x.clone()) for x in init]
    fused = LazyRMSprop(pa, lr=0.01, alpha=0.9, eps=eps, initial=initial, eps_root=eps_root)
    plain = LazyRMSprop(pb, lr=0.01, alpha=0.9, eps=eps, initial=initial, fused=False, eps_root=eps_root)
    assert fused.fused and not plain.fused
    for t in range(10):
        grads = []
        for s in shapes:
            if s == (40, 16) and t < 7:
                rows = torch.unique(torch.randint(0 if t < 4 else 20, 20 if t < 4 else 40, (8,), generator=g))
                grads.append(_sparse_grad(s, rows, g).coalesce())
            else:
                grads.append(torch.randn(*s, generator=g))
        for a, b, gr in zip(pa, pb, grads, strict=True):
            a.grad, b.grad = gr.clone(), gr.clone()
        with _no_torch_ops(monkeypatch):
            fused.step()
        plain.step()
        for a, b in zip(pa, pb, strict=True):
            torch.testing.assert_close(a.detach(), b.detach(), rtol=1e-6, atol=1e-7)
            sa, sb = fused.state[a], plain.state[b]
            torch.testing.assert_close(sa["square_avg"], sb["square_avg"], rtol=1e-6, atol=1e-9)
            assert torch.equal(sa["last_step"], sb["last_step"]) and float(sa["step"]) == float(sb["step"])
    fused.settle()
    plain.settle()
    for a, b in zip(pa, pb, strict=True):
        torch.testing.assert_close(fused.state[a]["square_avg"], plain.state[b]["square_avg"], rtol=1e-6, atol=1e-9)


def test_fused_step_on_an_uncoalesced_gradient_adds_repeated_rows():
    g = torch.Generator().manual_seed(4)
    rows = torch.tensor([5, 1, 5, 3, 1])
    vals = torch.randn(5, 6, generator=g)
    w0 = torch.randn(8, 6, generator=g)
    pa, pb = torch.nn.Parameter(w0.clone()), torch.nn.Parameter(w0.clone())
    oa, ob = LazyRMSprop([pa], lr=0.1, alpha=0.9), LazyRMSprop([pb], lr=0.1, alpha=0.9, fused=False)
    raw = torch.sparse_coo_tensor(rows[None], vals, (8, 6), check_invariants=False)
    assert not raw.is_coalesced()
    pa.grad = raw
    pb.grad = raw.coalesce()
    oa.step()
    ob.step()
    torch.testing.assert_close(pa.detach(), pb.detach(), rtol=1e-6, atol=1e-7)
    assert torch.equal(pa.detach()[[0, 2, 4, 6, 7]], w0[[0, 2, 4, 6, 7]])


def test_autograd_sparse_gradient_takes_the_kernel_and_matches(monkeypatch):
    """autograd hands the optimiser sparse_linear's gradient flagged uncoalesced; its rows are checked, not sorted."""
    w_a, b_a = make()
    w_b, b_b = make()
    fused = LazyRMSprop([w_a, b_a], lr=0.01, alpha=0.9)
    plain = LazyRMSprop([w_b, b_b], lr=0.01, alpha=0.9, fused=False)
    for idx, val, cnt, off in batches(5):
        for w, b, opt in ((w_a, b_a, fused), (w_b, b_b, plain)):
            opt.zero_grad(set_to_none=True)
            (sparse_linear(w, idx, val, cnt, off, sparse_grad=True) + b).square().sum().backward()
            clip_grad_norm([w, b], 1.0)
            if opt is fused:
                with _no_torch_ops(monkeypatch), monkeypatch.context() as m:
                    m.setattr(torch.Tensor, "coalesce", lambda self: pytest.fail("coalesced a unique-row gradient"))
                    opt.step()
            else:
                opt.step()
        torch.testing.assert_close(w_a.detach(), w_b.detach(), rtol=1e-6, atol=1e-7)
        torch.testing.assert_close(b_a.detach(), b_b.detach(), rtol=1e-6, atol=1e-7)


def test_other_dtypes_and_layouts_fall_back_to_torch_ops():
    g = torch.Generator().manual_seed(5)
    w0 = torch.randn(6, 4, generator=g, dtype=torch.float64)
    grad = torch.randn(4, 6, generator=g, dtype=torch.float64).t()  # non-contiguous
    pa, pb = torch.nn.Parameter(w0.clone()), torch.nn.Parameter(w0.clone())
    ref = torch.optim.RMSprop([pb], lr=0.01, alpha=0.9)
    opt = LazyRMSprop([pa], lr=0.01, alpha=0.9)
    for _ in range(3):
        pa.grad, pb.grad = grad.clone(), grad.clone()
        opt.step()
        ref.step()
    torch.testing.assert_close(pa.detach(), pb.detach())
    scalar = torch.nn.Parameter(torch.tensor(1.5))
    scalar.grad = torch.tensor(0.25)
    LazyRMSprop([scalar], lr=0.1, alpha=0.9).step()
    assert float(scalar.detach()) == pytest.approx(1.5 - 0.1 * 0.25 / (0.1 * 0.25**2) ** 0.5, rel=1e-5)


def test_clip_grad_norm_matches_torch_on_mixed_layouts():
    g = torch.Generator().manual_seed(6)
    params = [torch.nn.Parameter(torch.zeros(20, 3)), torch.nn.Parameter(torch.zeros(5, 7)),
              torch.nn.Parameter(torch.zeros(4, dtype=torch.float64))]
    dense = [torch.randn(20, 3, generator=g) * 3, torch.randn(7, 5, generator=g).t() * 3,
             torch.randn(4, generator=g, dtype=torch.float64)]
    params[0].grad = dense[0].to_sparse_coo().coalesce()
    params[1].grad = dense[1].clone()
    params[2].grad = dense[2].clone()
    ref = [torch.nn.Parameter(torch.zeros_like(d)) for d in dense]
    for r, d in zip(ref, dense, strict=True):
        r.grad = d.clone()
    n_ref = float(torch.nn.utils.clip_grad_norm_(ref, 2.0))
    n = clip_grad_norm(params, 2.0)
    assert n == pytest.approx(n_ref, rel=1e-6)  # torch sums in float32; ours in float64:
    assert n == pytest.approx(float(sum(d.double().square().sum() for d in dense).sqrt()), rel=1e-12)
    torch.testing.assert_close(params[0].grad.to_dense(), ref[0].grad)
    torch.testing.assert_close(params[1].grad, ref[1].grad)
    torch.testing.assert_close(params[2].grad, ref[2].grad)
    assert clip_grad_norm(params, 0.0) == pytest.approx(2.0, rel=1e-5)  # 0: measure only


# --- sparse_linear: one output column has its own kernels ------------------------------------------------


def test_sparse_linear_single_column_equals_the_generic_kernels_and_dense_math():
    g = torch.Generator().manual_seed(7)
    rows, k, f = 50, 6, 10
    idx = torch.randint(0, f, (rows, k), generator=g, dtype=torch.int32)
    val = torch.rand(rows, k, generator=g)
    cnt = torch.randint(0, k + 1, (rows,), generator=g, dtype=torch.int32)
    off = torch.randint(0, 3, (rows,), generator=g) * f
    w = torch.nn.Parameter(torch.randn(3 * f, 1, generator=g))
    out = sparse_linear(w, idx, val, cnt, off)
    grad_out = torch.randn(rows, 1, generator=g)
    out.backward(grad_out)
    # the generic kernels (any width) give the same bits
    ref_out = np.empty((rows, 1), np.float32)
    sparse._forward(idx.numpy(), val.numpy(), cnt.numpy(), off.numpy(), w.detach().numpy(), ref_out)
    ref_grad = np.zeros((3 * f, 1), np.float32)
    sparse._backward(idx.numpy(), val.numpy(), cnt.numpy(), off.numpy(), grad_out.numpy(), ref_grad)
    assert np.array_equal(out.detach().numpy(), ref_out)
    assert np.array_equal(w.grad.numpy(), ref_grad)
    # and the dense product
    dense = torch.zeros(rows, 3 * f)
    for b in range(rows):
        for j in range(int(cnt[b])):
            dense[b, int(off[b]) + int(idx[b, j])] += val[b, j]
    torch.testing.assert_close(out.detach(), dense @ w.detach())
    torch.testing.assert_close(w.grad, dense.t() @ grad_out)


# --- the learner runs on config.threads ------------------------------------------------------------------


def test_learner_update_runs_on_the_configured_threads():
    from sketchrl.agents.policy import CategoricalStop
    from sketchrl.training.config import TrainConfig
    from sketchrl.training.learner import Learner
    from sketchrl.training.sampler import Batch

    class Tiny(torch.nn.Module):
        action_kind = "discrete"
        policy_output = CategoricalStop()

        def __init__(self):
            super().__init__()
            self.pi = torch.nn.Linear(3, 4)
            self.v = torch.nn.Linear(3, 1)

        def forward_policy(self, obs):
            return self.pi(obs)

        def value(self, obs):
            return self.v(obs).squeeze(1)

        def observe(self, obs):
            pass

    g = torch.Generator().manual_seed(8)
    batch = Batch(obs=torch.randn(10, 3, generator=g), action=torch.randint(0, 4, (10,), generator=g),
                  returns=torch.rand(10, generator=g), actor_mask=torch.ones(10, dtype=torch.bool),
                  episode_task=np.zeros(2, np.int64), episode_reward=np.zeros(2), episode_length=np.full(2, 5))
    learner = Learner(Tiny(), TrainConfig(threads=1))
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)  # what numba's OpenMP start-up does to torch
        out = learner.update(batch)
        assert torch.get_num_threads() == 1
        assert np.isfinite(out["grad_norm"]) and out["grad_norm"] > 0
    finally:
        torch.set_num_threads(before)


def test_sparse_linear_kernels_keep_the_sequential_sums_bit_for_bit():
    """Four slots per pass: every sum still runs slot by slot (checked bit for bit), also with a repeated index."""
    g = torch.Generator().manual_seed(9)
    rows, k, f, h = 40, 11, 13, 24
    idx = torch.randint(0, f, (rows, k), generator=g, dtype=torch.int32)
    idx[::3, 2] = idx[::3, 1]  # the same weight row twice in a row's slots
    val = torch.rand(rows, k, generator=g)
    cnt = torch.arange(rows, dtype=torch.int32) % (k + 1)  # every remainder mod 4
    off = torch.randint(0, 2, (rows,), generator=g) * f
    grad_out = torch.randn(rows, h, generator=g)
    w_np = torch.randn(2 * f, h, generator=g).numpy()
    ref_out = np.zeros((rows, h), np.float32)
    ref_grad = np.zeros((2 * f, h), np.float32)
    for b in range(rows):
        for j in range(int(cnt[b])):
            r = int(off[b]) + int(idx[b, j])
            ref_out[b] = ref_out[b] + val[b, j].numpy() * w_np[r]
            ref_grad[r] = ref_grad[r] + val[b, j].numpy() * grad_out[b].numpy()
    for sparse_grad in (False, True):
        w = torch.nn.Parameter(torch.from_numpy(w_np.copy()))
        out = sparse_linear(w, idx, val, cnt, off, sparse_grad=sparse_grad)
        out.backward(grad_out)
        assert np.array_equal(out.detach().numpy(), ref_out)
        assert w.grad.is_sparse == sparse_grad
        assert np.array_equal(w.grad.to_dense().numpy(), ref_grad)
