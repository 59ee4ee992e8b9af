"""RMSProp that updates only the rows a sparse gradient touches, lazily and exactly.

Dense RMSProp (torch's, no momentum, not centred) does, every step,
``v = alpha v + (1 - alpha) g^2`` and ``p -= lr g / (sqrt(v) + eps)``. A row whose
gradient is zero only decays: ``v = alpha v``, ``p`` unchanged. So for a
parameter with a sparse (row) gradient it is enough to remember when each row
was last updated and, when it is touched again k steps later, apply
``v = alpha^k v + (1 - alpha) g^2`` -- the same numbers without walking the
untouched rows. The craft agent's first layer (8 x 1076 x 128 weights) sees
~15 % of its rows per batch. Parameters with dense gradients get the plain
dense update. The gradient-norm clip is applied in place
(:func:`clip_grad_norm`) and handles sparse gradients.
"""

from __future__ import annotations

import torch


def clip_grad_norm(params: list[torch.Tensor], max_norm: float) -> float:
    """Scale the gradients so their global L2 norm is at most ``max_norm`` (0: no clip); returns the norm."""
    total = torch.zeros((), dtype=torch.float64)
    grads = []
    for p in params:
        g = p.grad
        if g is None:
            continue
        vals = g._values() if g.is_sparse else g
        grads.append(vals)
        total += vals.double().square().sum()
    norm = float(total.sqrt())
    if max_norm > 0 and norm > max_norm:
        coef = max_norm / (norm + 1e-6)
        for vals in grads:
            vals.mul_(coef)
    return norm


class LazyRMSprop(torch.optim.Optimizer):
    """``initial``: the starting squared-gradient average (torch: 0; TensorFlow 0.x: 1.0)."""

    def __init__(self, params, lr: float = 1e-3, alpha: float = 0.99, eps: float = 1e-8, initial: float = 0.0):
        if lr <= 0:
            raise ValueError(f"lr must be > 0, got {lr}")
        if initial < 0:
            raise ValueError(f"initial must be >= 0, got {initial}")
        super().__init__(params, {"lr": lr, "alpha": alpha, "eps": eps, "initial": initial})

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
                v = state["square_avg"]
                if g.is_sparse:
                    rows = g._indices()[0]
                    vals = g._values()
                    k = (t - state["last_step"][rows]).to(v.dtype)
                    decay = torch.pow(torch.tensor(alpha, dtype=v.dtype), k).view(-1, *([1] * (v.dim() - 1)))
                    v_rows = v[rows].mul_(decay).addcmul_(vals, vals, value=1 - alpha)
                    v[rows] = v_rows
                    p[rows] -= lr * vals / (v_rows.sqrt() + eps)
                    state["last_step"][rows] = t
                else:
                    if p.dim():
                        k = (t - state["last_step"]).to(v.dtype)
                        if bool((k > 1).any()):  # catch up rows decayed lazily by earlier sparse steps
                            v.mul_(torch.pow(torch.tensor(alpha, dtype=v.dtype), k - 1).view(-1, *([1] * (v.dim() - 1))))
                        state["last_step"].fill_(t)
                    v.mul_(alpha).addcmul_(g, g, value=1 - alpha)
                    p.addcdiv_(g, v.sqrt().add_(eps), value=-lr)
        return None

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
