"""The actor-critic loss and its gradient for the symbol MLPs, in one numba kernel (``--learner fused``).

The learner's ``ac`` rule (:mod:`sketchrl.training.learner`) builds the loss
from about thirty small torch ops and differentiates it with autograd; at the
craft agent's batch size (~2,000 rows) most of that time is framework
overhead, not arithmetic. :func:`ac_gradients` computes the same loss and
gradients row by row, reading each row's own symbol's weights only (the
torch forward multiplies every row by every symbol's second layer and gathers):

for row b with symbol m, task k, action a, return R, actor mask mu, and the
scale s (1/N for ``loss_scale="mean"``, else 1)::

    h = relu(W1[m] x + b1[m]);  z = W2[m] h + b2[m];  p = softmax(z)
    V = c[k] + w[k] . x                      (the critic; per kind below)
    A = R - V                                (detached for the actor)
    loss_b = s * (-mu A log p_a - c_e mu H(p) + c_c (R - V)^2)
    dz_j  = s mu (A (p_j - [j = a]) + c_e p_j (log p_j + H))
    dV    = 2 s c_c (V - R)

With ``behaviour`` probabilities mu_b (``--off-policy-correction truncated-is``) the
actor's advantage is ``A * min(1, p_a / mu_b)`` (the weight detached).

With ``moves`` entropy, H and its gradient cover the softmax over the world's
actions alone (the STOP logit's entropy gradient is 0). Gradients land in the
layouts :class:`~sketchrl.training.optim.LazyRMSprop` takes: the first layer's
as the sorted rows the batch read (:func:`sketchrl.agents.sparse._touched_rows`,
so the optimiser touches the same rows as with autograd's sparse gradient), the
rest dense. Results agree with autograd to float32 rounding (the sums run in
another order), tested in ``tests/test_ac_gradient.py``.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import torch

from sketchrl.agents.sparse import _sparse_row, _touched_rows

_NO_BEHAVIOUR = np.zeros(0, np.float32)

#: critic kinds the kernel reads: (per task, linear in the features)
CRITIC_LAYOUT = {"state+task": (True, True), "state": (False, True), "task": (True, False), "none": (False, False)}


@nb.njit(cache=True, inline="always")
def _dot(x, w, r):
    """``x . w[r]`` in float32 with eight partial sums (one running sum waits on every add)."""
    hidden = x.shape[0]
    a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = np.float32(0.0)
    h = 0
    while h + 8 <= hidden:
        a0 += x[h] * w[r, h]
        a1 += x[h + 1] * w[r, h + 1]
        a2 += x[h + 2] * w[r, h + 2]
        a3 += x[h + 3] * w[r, h + 3]
        a4 += x[h + 4] * w[r, h + 4]
        a5 += x[h + 5] * w[r, h + 5]
        a6 += x[h + 6] * w[r, h + 6]
        a7 += x[h + 7] * w[r, h + 7]
        h += 8
    while h < hidden:
        a0 += x[h] * w[r, h]
        h += 1
    return ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7))


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _ac_kernel(indices, values, counts, critic_counts, symbol, task, action, returns, mask,
               w1, b1, w2t, b2, cw, cb, feature_size, critic_size, per_task, linear, moves,
               scale, entropy_coef, critic_coef, position, behaviour,
               g_w1, g_b1, g_w2t, g_b2, g_cw, g_cb, sums):
    hidden = b1.shape[1]
    num_actions = b2.shape[1]
    pre = np.empty(hidden, np.float32)
    act = np.empty(hidden, np.float32)
    dpre = np.empty(hidden, np.float32)
    z = np.empty(num_actions, np.float64)
    prob = np.empty(num_actions, np.float64)  # exp(z - max z), unnormalised
    dz = np.empty(num_actions, np.float32)
    entropy_width = num_actions - 1 if moves else num_actions
    actor_sum = 0.0
    critic_sum = 0.0
    entropy_sum = 0.0
    for b in range(symbol.shape[0]):
        m = symbol[b]
        n = counts[b]
        base = m * feature_size
        _sparse_row(indices, values, b, n, base, w1, pre)
        for h in range(hidden):
            x = pre[h] + b1[m, h]
            pre[h] = x
            act[h] = x if x > 0.0 else np.float32(0.0)
        col = m * num_actions
        for j in range(num_actions):
            z[j] = _dot(act, w2t, col + j) + b2[m, j]
        # critic
        head = task[b] if per_task else 0
        v = np.float64(cb[head])
        nc = critic_counts[b]
        if linear:
            cbase = head * critic_size
            for k in range(nc):
                v += values[b, k] * cw[cbase + indices[b, k], 0]
        ret = np.float64(returns[b])
        err = ret - v
        critic_sum += err * err
        dv = np.float32(2.0 * scale * critic_coef * (v - ret))
        g_cb[head] += dv
        if linear:
            for k in range(nc):
                g_cw[cbase + indices[b, k], 0] += values[b, k] * dv
        if not mask[b]:
            continue
        # softmax over all actions (the policy) and over the entropy's actions, from one set of exps
        top = z[0]
        for j in range(1, num_actions):
            top = max(top, z[j])
        total = 0.0
        entropy_total = 0.0
        for j in range(num_actions):
            e = np.exp(z[j] - top)
            prob[j] = e
            total += e
            if j < entropy_width:
                entropy_total += e
        log_total = np.log(total) + top
        elog_total = np.log(entropy_total) + top
        a = action[b]
        adv = err
        if behaviour.shape[0] > 0:
            adv *= min(1.0, prob[a] / total / np.float64(behaviour[b]))
        actor_sum += -adv * (z[a] - log_total)
        ent = 0.0
        for j in range(entropy_width):
            q = prob[j] / entropy_total
            ent -= q * (z[j] - elog_total)
        entropy_sum += ent
        for j in range(num_actions):
            g = adv * (prob[j] / total)
            if j == a:
                g -= adv
            if j < entropy_width:
                g += entropy_coef * (prob[j] / entropy_total) * ((z[j] - elog_total) + ent)
            dz[j] = np.float32(scale * g)
        for j in range(num_actions):
            g_b2[m, j] += dz[j]
        for h in range(hidden):
            dpre[h] = 0.0
        for j in range(num_actions):
            d = dz[j]
            r = col + j
            for h in range(hidden):
                dpre[h] += w2t[r, h] * d
                g_w2t[r, h] += act[h] * d
        for h in range(hidden):
            if pre[h] <= 0.0:
                dpre[h] = 0.0
            g_b1[m, h] += dpre[h]
        for k in range(n):
            v_k = values[b, k]
            r = position[base + indices[b, k]]
            for h in range(hidden):
                g_w1[r, h] += v_k * dpre[h]
    sums[0] = actor_sum
    sums[1] = critic_sum
    sums[2] = entropy_sum


def ac_gradients(policies: torch.nn.Module, critic: torch.nn.Module, obs, action: torch.Tensor,
                 returns: torch.Tensor, actor_mask: torch.Tensor, *, scale: float, entropy_coef: float,
                 critic_coef: float, moves: bool, critic_counts: np.ndarray | None = None,
                 behaviour_prob: torch.Tensor | None = None,
                 ) -> tuple[dict[str, float], dict[torch.Tensor, torch.Tensor]]:
    """Losses (summed over the batch, unscaled) and each parameter's gradient.

    ``policies`` is a :class:`~sketchrl.agents.modular.SymbolMLPs`, ``critic`` a
    :class:`~sketchrl.agents.critic.Critic`; returns ``({"actor", "critic",
    "entropy"}, {parameter: gradient})``, the first layer's gradient a coalesced
    sparse COO tensor of the rows the batch read. Dense observations (the maze's
    12 features) are read as sparse rows with every feature active.

    ``critic_counts``: the critic reads only each row's first ``critic_counts[b]``
    entries (the joint agent's policy input appends the sketch code to the
    features the critic sees); default: all of them. ``behaviour_prob``: the
    sampling policy's probability of each row's action (the truncated-IS actor
    weight, module docstring); None: no correction.
    """
    if critic.kind not in CRITIC_LAYOUT:
        raise ValueError(f"the fused ac kernel has no critic {critic.kind!r} "
                         f"(it reads {', '.join(CRITIC_LAYOUT)}; use --learner torch)")
    per_task, linear = CRITIC_LAYOUT[critic.kind]
    f = policies.feature_size
    if obs.sparse:
        indices = obs.active_indices.numpy()
        values = obs.active_values.numpy()
        counts = (obs.active_counts if obs.active_counts is not None
                  else torch.full((len(obs),), indices.shape[1], dtype=torch.int32)).numpy()
    else:
        values = np.ascontiguousarray(obs.features.numpy())
        indices = np.broadcast_to(np.arange(f, dtype=np.int32), values.shape).copy()
        counts = np.full(len(obs), f, np.int32)
    if critic_counts is None:
        critic_counts = counts
    symbol = obs.symbol.numpy()
    w1 = policies.w1.detach().numpy()
    position = np.zeros(w1.shape[0], np.int64)
    rows = _touched_rows(indices, counts, symbol * f, w1.shape[0], position)
    g_w1 = np.zeros((len(rows), w1.shape[1]), np.float32)
    g_b1 = np.zeros(policies.b1.shape, np.float32)
    w2t = np.ascontiguousarray(policies.w2.detach().numpy().T)  # (S*A, H): each symbol-action's weights in a row
    g_w2t = np.zeros(w2t.shape, np.float32)
    g_b2 = np.zeros(policies.b2.shape, np.float32)
    g_cb = np.zeros(critic.bias.shape, np.float32)
    cw = critic.weight.detach().numpy() if linear else np.zeros((1, 1), np.float32)
    g_cw = np.zeros(cw.shape, np.float32)
    sums = np.zeros(3, np.float64)
    _ac_kernel(indices, values, counts, np.ascontiguousarray(critic_counts, np.int32), symbol, obs.task.numpy(), action.numpy(), returns.numpy(),
               actor_mask.numpy(), w1, policies.b1.detach().numpy(), w2t,
               policies.b2.detach().numpy(), cw, critic.bias.detach().numpy(), f, critic.feature_size,
               per_task, linear, moves,
               float(scale), float(entropy_coef), float(critic_coef), position,
               _NO_BEHAVIOUR if behaviour_prob is None else behaviour_prob.numpy(),
               g_w1, g_b1, g_w2t, g_b2, g_cw, g_cb, sums)
    grads = {
        policies.w1: torch.sparse_coo_tensor(torch.from_numpy(rows)[None], torch.from_numpy(g_w1), w1.shape,
                                             is_coalesced=True, check_invariants=False),
        policies.b1: torch.from_numpy(g_b1), policies.w2: torch.from_numpy(np.ascontiguousarray(g_w2t.T)),
        policies.b2: torch.from_numpy(g_b2), critic.bias: torch.from_numpy(g_cb),
    }
    if linear:
        grads[critic.weight] = torch.from_numpy(g_cw)
    return {"actor": float(sums[0]), "critic": float(sums[1]), "entropy": float(sums[2])}, grads
