"""RMSProp that updates only the rows a sparse gradient touches, lazily and exactly.

Dense RMSProp (torch's, no momentum, not centred) does, every step,
``v = alpha v + (1 - alpha) g^2`` and ``p -= lr g / (sqrt(v + eps_root) + eps)``
(torch: ``eps_root = 0``; TensorFlow: ``eps = 0`` and its epsilon under the root,
``eps_root``). A row whose
gradient is zero only decays: ``v = alpha v``, ``p`` unchanged. So for a
parameter with a sparse (row) gradient it is enough to remember when each row
was last updated and, when it is touched again k steps later, apply
``v = alpha^k v + (1 - alpha) g^2`` -- the same numbers without walking the
untouched rows. The craft agent's first layer (8 x 1076 x 128 weights) sees
~15 % of its rows per batch. Parameters with dense gradients get the plain
dense update. The gradient-norm clip is applied in place
(:func:`clip_grad_norm`) and handles sparse gradients.

A parameter whose ``grad`` is None is skipped, its average kept (torch's
behaviour; TensorFlow's dense update would decay it). The modular, joint and
independent agents stack their modules and task critics into shared tensors,
so each of their tensors has a gradient in every update and the lazy rows
give TensorFlow's numbers.

For float32 parameters each parameter's update is one numba kernel working in
place on the numpy views of ``p``, ``square_avg`` and ``last_step``: the float32
operations of the torch ops it replaces, in their order (torch's vectorised ops
may fuse a multiply-add or round a square root differently, so the two agree to
float32 rounding, not always bit for bit); they avoid the gathers, scatters
and temporaries of the torch ops (``benchmarks/learner_speed.py`` times the
update, benchmarks/RESULTS.md has the numbers). Other dtypes, non-contiguous or
empty tensors and 0-dim parameters take the torch ops; ``fused=False`` forces
them everywhere (the reference in the tests).

:func:`clip_grad_norm` is the one gradient clip of every update rule: the
global L2 norm summed in float64 over dense and sparse gradients.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import torch


@nb.njit(cache=True, nogil=True)
def _sumsq(x):
    """Sum of squares of a float32 array in float64 (each square is exact in float64)."""
    acc = np.zeros(8, np.float64)
    n = x.size
    flat = x.reshape(n)
    m = n - n % 8
    for i in range(0, m, 8):
        for j in range(8):
            d = np.float64(flat[i + j])
            acc[j] += d * d
    for i in range(m, n):
        d = np.float64(flat[i])
        acc[0] += d * d
    return acc.sum()


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _sparse_step(p, v, last, rows, vals, t, lr, alpha, one_minus_alpha, eps, eps_root):
    """Rows ``rows`` of (R, C) ``p`` and ``v`` take ``vals``; their pending decay ``alpha^(t - last)`` first.

    Returns False, changing nothing, unless ``rows`` is strictly increasing (each row once).
    """
    for j in range(1, rows.shape[0]):
        if rows[j] <= rows[j - 1]:
            return False
    cols = p.shape[1]
    for j in range(rows.shape[0]):
        r = rows[j]
        decay = alpha ** np.float32(t - last[r])
        last[r] = t
        for c in range(cols):
            g = vals[j, c]
            x = v[r, c] * decay + one_minus_alpha * g * g
            v[r, c] = x
            p[r, c] = p[r, c] - lr * g / (np.sqrt(x + eps_root) + eps)
    return True


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _dense_step(p, v, grad, last, t, neg_lr, alpha, one_minus_alpha, eps, eps_root):
    """All of (R, C) ``p``; a row left behind by earlier sparse steps first catches up its decay."""
    rows, cols = p.shape
    for r in range(rows):
        k = t - last[r]
        if k > 1:
            decay = alpha ** np.float32(k - 1)
            for c in range(cols):
                v[r, c] = v[r, c] * decay
        last[r] = t
    n = rows * cols
    p, v, grad = p.reshape(n), v.reshape(n), grad.reshape(n)
    for i in range(n):
        g = grad[i]
        x = v[i] * alpha + one_minus_alpha * g * g
        v[i] = x
        p[i] = p[i] + neg_lr * g / (np.sqrt(x + eps_root) + eps)


def _fusable(*tensors: torch.Tensor) -> bool:
    return all(x.dtype == torch.float32 and x.is_contiguous() and x.dim() and x.numel() for x in tensors)


def clip_grad_norm(params: list[torch.Tensor], max_norm: float) -> float:
    """Scale the gradients so their global L2 norm is at most ``max_norm`` (0: no clip); returns the norm."""
    total = 0.0
    grads = []
    for p in params:
        g = p.grad
        if g is None:
            continue
        vals = g._values() if g.is_sparse else g
        grads.append(vals)
        if _fusable(vals):
            total += float(_sumsq(vals.detach().numpy()))
        else:
            total += float(vals.double().square().sum())
    norm = total ** 0.5
    if max_norm > 0 and norm > max_norm:
        coef = max_norm / (norm + 1e-6)
        for vals in grads:
            vals.mul_(coef)
    return norm


class LazyRMSprop(torch.optim.Optimizer):
    """``initial``: the starting squared-gradient average (torch: 0; TensorFlow 0.x: 1.0).

    ``eps`` is added to the root, ``eps_root`` under it (TensorFlow's epsilon).
    ``fused=False``: every update with torch ops (the reference the kernels are tested against).
    """

    def __init__(self, params, lr: float = 1e-3, alpha: float = 0.99, eps: float = 1e-8, initial: float = 0.0,
                 fused: bool = True, eps_root: float = 0.0):
        if lr <= 0:
            raise ValueError(f"lr must be > 0, got {lr}")
        if initial < 0:
            raise ValueError(f"initial must be >= 0, got {initial}")
        if eps < 0 or eps_root < 0 or eps + eps_root <= 0:
            raise ValueError(f"eps and eps_root must be >= 0 and not both 0, got {eps} and {eps_root}")
        super().__init__(params, {"lr": lr, "alpha": alpha, "eps": eps, "initial": initial, "eps_root": eps_root})
        self.fused = fused

    def load_state_dict(self, state_dict) -> None:  # type: ignore[override]
        for key, state in state_dict["state"].items():
            missing = {"step", "square_avg", "last_step"} - set(state)
            if missing:
                raise ValueError(f"optimiser state of parameter {key} lacks {sorted(missing)} "
                                 "(written by an older sketchrl)")
        super().load_state_dict(state_dict)

    @torch.no_grad()
    def step(self, closure=None):  # type: ignore[override]
        if closure is not None:
            raise ValueError("LazyRMSprop does not take a closure")
        for group in self.param_groups:
            lr, alpha, eps = group["lr"], group["alpha"], group["eps"]
            eps_root = group.get("eps_root", 0.0)
            # the float32 scalars torch's ops would use (python floats are rounded to the tensor's dtype)
            f32 = (np.float32(lr), np.float32(-lr), np.float32(alpha), np.float32(1 - alpha), np.float32(eps),
                   np.float32(eps_root))
            for p in group["params"]:
                g = p.grad
                if g is None:
                    continue
                state = self.state[p]
                if not state:
                    state["step"] = torch.tensor(0.0)
                    state["square_avg"] = torch.full_like(p, group["initial"])
                    state["last_step"] = torch.zeros(p.shape[0] if p.dim() else 1, dtype=torch.int64)
                state["step"] += 1
                t = int(state["step"])
                v, last = state["square_avg"], state["last_step"]
                if g.is_sparse:
                    # autograd drops the coalesced flag of sparse_linear's gradient: the kernel checks the rows
                    if not (self.fused and self._sparse_fused(p, v, last, g, t, f32)):
                        g = g if g.is_coalesced() else g.coalesce()
                        if not (self.fused and self._sparse_fused(p, v, last, g, t, f32)):
                            _sparse_step_torch(p, v, last, g._indices()[0], g._values(), t, lr, alpha, eps, eps_root)
                elif self.fused and _fusable(p, v, g) and last.is_contiguous():
                    n = p.shape[0]
                    _dense_step(p.detach().view(n, -1).numpy(), v.view(n, -1).numpy(), g.view(n, -1).numpy(), last.numpy(),
                                t, f32[1], f32[2], f32[3], f32[4], f32[5])
                else:
                    _dense_step_torch(p, v, last, g, t, lr, alpha, eps, eps_root)
        return None

    @staticmethod
    def _sparse_fused(p, v, last, g, t, f32) -> bool:
        """The sparse update as one kernel; False (nothing done) if it does not apply."""
        rows, vals = g._indices()[0], g._values()
        if not (_fusable(p, v, vals) and last.is_contiguous() and rows.is_contiguous()):
            return False
        n = p.shape[0]
        return _sparse_step(p.detach().view(n, -1).numpy(), v.view(n, -1).numpy(), last.numpy(), rows.numpy(),
                            vals.view(vals.shape[0], -1).numpy(), t, f32[0], f32[2], f32[3], f32[4], f32[5])

    def settle(self) -> None:
        """Apply every pending lazy decay (``square_avg`` then equals dense RMSProp's)."""
        for group in self.param_groups:
            for p in group["params"]:
                state = self.state.get(p)
                if not state or p.dim() == 0:
                    continue
                t = int(state["step"])
                k = (t - state["last_step"]).to(state["square_avg"].dtype)
                shape = (-1, *([1] * (p.dim() - 1)))
                state["square_avg"].mul_(torch.pow(torch.tensor(group["alpha"]), k).view(shape))
                state["last_step"].fill_(t)


def _sparse_step_torch(p, v, last, rows, vals, t, lr, alpha, eps, eps_root) -> None:
    k = (t - last[rows]).to(v.dtype)
    decay = torch.pow(torch.tensor(alpha, dtype=v.dtype), k).view(-1, *([1] * (v.dim() - 1)))
    v_rows = v[rows].mul_(decay).addcmul_(vals, vals, value=1 - alpha)
    v[rows] = v_rows
    p[rows] -= lr * vals / ((v_rows + eps_root).sqrt() + eps)
    last[rows] = t


def _dense_step_torch(p, v, last, g, t, lr, alpha, eps, eps_root) -> None:
    if p.dim():
        k = (t - last).to(v.dtype)
        if bool((k > 1).any()):  # catch up rows decayed lazily by earlier sparse steps
            v.mul_(torch.pow(torch.tensor(alpha, dtype=v.dtype), k - 1).view(-1, *([1] * (v.dim() - 1))))
        last.fill_(t)
    v.mul_(alpha).addcmul_(g, g, value=1 - alpha)
    p.addcdiv_(g, v.add(eps_root).sqrt_().add_(eps), value=-lr)
