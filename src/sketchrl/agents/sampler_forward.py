"""The sampler's policy forward and action draw, without per-op framework overhead.

The sampler runs the policy on N rows per env step (N = 256 by default), tens
of millions of times per run. Through torch that is ~15 small ops per step
(the sparse first layer behind an autograd Function, bias gathers, the
all-symbols second layer, a gather, softmax, cumsum, the draw), each with a
few microseconds of dispatch. Two replacements, both reading the weights the
learner updates in place (numpy views of the parameters, no copies):

* **exact** (``--preset paper``): the same arithmetic as the torch path, bit for
  bit. The elementwise and sequential parts run in numba kernels written with
  torch's order of float32 operations (the sparse first layer + bias + ReLU,
  the gather of the row's symbol + bias, the inverse-CDF draw with torch's
  float64-accumulated cumsum); the two ops whose rounding is the library's own
  stay torch calls: the second layer's matmul (``torch.mm`` into a buffer
  allocated by torch, so its alignment is torch's) and the softmax
  (``torch._softmax`` into a buffer). So the same uniforms give the same
  actions as :func:`sketchrl.agents.policy.sample_categorical`, and a run's
  metrics do not change (``tests/test_sampler_forward.py``).
* **fused** (the default): one numba kernel per step over all rows:
  sparse (or dense) first layer, ReLU, only the row's own symbol's logits (1/S
  of the second layer's work), a float64 softmax and the draw. Its
  probabilities equal torch's to float32 rounding (< 1e-5) and it consumes the
  same uniforms, so a draw differs only where a uniform falls within rounding
  of a CDF boundary (about once per 10^6-10^7 draws): a run's metrics are
  then close to the default's but not identical (benchmarks/RESULTS.md).

Both draw one uniform per row from the sampler's torch generator
(``torch.rand(N, 1, generator)``, as ``sample_categorical`` does), so the
generator's state, and so checkpoints and ``--resume``, behave as before.

Agents expose this through ``sampler_forward(fused) -> SamplerForward | None``
(the modular, independent and joint agents); agents without it go through
:meth:`Agent.forward_policy` and :meth:`PolicyOutput.sample`.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import torch

from sketchrl.agents.base import ObsBatch
from sketchrl.agents.sparse import _sparse_row

# --- kernels shared by both paths ----------------------------------------------------


@nb.njit(cache=True, inline="always")
def _bias_relu(row, bias_row, extra, extra_key, b):
    """``row = relu(row [+ extra[extra_key[b]]] + bias_row)`` in place (no extra when ``extra`` has no rows)."""
    if extra.shape[0] > 0:
        e = extra[extra_key[b]]
        for h in range(row.shape[0]):
            x = (row[h] + e[h]) + bias_row[h]
            row[h] = x if x > 0.0 else np.float32(0.0)
    else:
        for h in range(row.shape[0]):
            x = row[h] + bias_row[h]
            row[h] = x if x > 0.0 else np.float32(0.0)


@nb.njit(cache=True, nogil=True)
def hidden_sparse(indices, values, counts, offset_key, feature_size, weight, bias, bias_key,
                  extra, extra_key, out):
    """``out[b] = relu((sparse(b) [+ extra[extra_key[b]]]) + bias[bias_key[b]])`` in float32.

    ``sparse(b)`` reads weight rows ``offset_key[b] * feature_size + index``;
    ``extra`` (rows, H) is added before the bias when it has rows (the joint
    agent's sketch term), as torch's ``pre + sketch + b1`` does.
    """
    for b in np.argsort(offset_key, kind="mergesort"):  # rows of one weight block together (cache)
        row = out[b]
        _sparse_row(indices, values, b, counts[b], offset_key[b] * feature_size, weight, row)
        _bias_relu(row, bias[bias_key[b]], extra, extra_key, b)


@nb.njit(cache=True, nogil=True)
def gather_bias(every, symbol, num_actions, bias, out):
    """``out[b, a] = every[b, symbol[b] * A + a] + bias[symbol[b], a]`` (float32)."""
    for b in range(out.shape[0]):
        s = symbol[b]
        base = s * num_actions
        for a in range(num_actions):
            out[b, a] = every[b, base + a] + bias[s, a]


@nb.njit(cache=True, nogil=True)
def draw_from_probs(probs, u, out):
    """``sample_categorical``'s draw from its softmax: cumsum accumulated in float64, rounded
    to float32 per entry (torch's CPU cumsum), ``u * cdf[-1]`` in float32, count of
    ``cdf <= u``, clamped to the last action."""
    a_count = probs.shape[1]
    cdf = np.empty(a_count, np.float32)
    for b in range(probs.shape[0]):
        acc = 0.0
        for a in range(a_count):
            acc += np.float64(probs[b, a])
            cdf[a] = np.float32(acc)
        x = np.float32(u[b] * cdf[a_count - 1])
        n = 0
        for a in range(a_count):
            if cdf[a] <= x:
                n += 1
        out[b] = min(n, a_count - 1)


# --- the fused kernel ----------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _softmax_draw(logit, u, probs_out, chosen_out, b):
    """Float64 softmax of ``logit`` (written to ``probs_out[b]`` if it has rows) and the
    inverse-CDF draw at ``u * total``; returns the action, whose probability goes to
    ``chosen_out[b]`` if it has rows."""
    a_count = logit.shape[0]
    m = logit[0]
    for a in range(1, a_count):
        if logit[a] > m:
            m = logit[a]
    total = 0.0
    for a in range(a_count):
        e = np.exp(logit[a] - m)
        logit[a] = e
        total += e
    if probs_out.shape[0] > 0:
        for a in range(a_count):
            probs_out[b, a] = logit[a] / total
    x = np.float64(u) * total
    acc = 0.0
    n = 0
    for a in range(a_count):
        acc += logit[a]
        if acc <= x:
            n += 1
    n = min(n, a_count - 1)
    if chosen_out.shape[0] > 0:
        chosen_out[b] = logit[n] / total
    return n


@nb.njit(cache=True, nogil=True, fastmath=True)
def _own_logits(row, w2t, s, b2, logit):
    """``logit[a] = row . w2t[s, a] + b2[s, a]``: the second layer for symbol ``s`` only.

    ``w2t`` (S, A, H) is the second layer's weight laid out per symbol and action,
    so each dot product is one contiguous (vectorised, reassociated) float32 sum.
    """
    hidden = row.shape[0]
    for a in range(logit.shape[0]):
        acc = np.float32(0.0)
        w = w2t[s, a]
        for h in range(hidden):
            acc += row[h] * w[h]
        logit[a] = np.float64(acc) + np.float64(b2[s, a])


@nb.njit(cache=True, nogil=True)
def fused_sparse(indices, values, counts, offset_key, feature_size, w1, b1, bias_key, extra, extra_key,
                 w2t, b2, symbol, u, out, probs_out, chosen_out):
    """One step of the modular (or joint) policy for sparse rows: actions into ``out``.

    Row b: ``h = relu(sparse(b) [+ extra[extra_key[b]]] + b1[bias_key[b]])`` (float32,
    the exact path's bits), the logits of its own symbol ``s = symbol[b]`` only
    (:func:`_own_logits`), a float64 softmax and the draw at ``u[b]``. ``probs_out``
    (B, A) receives the probabilities when it has rows (tests), ``chosen_out`` (B,)
    the drawn action's.
    """
    hidden = w1.shape[1]
    row = np.empty(hidden, np.float32)
    logit = np.empty(b2.shape[1], np.float64)
    for b in np.argsort(offset_key, kind="mergesort"):  # rows of one weight block together (cache)
        _sparse_row(indices, values, b, counts[b], offset_key[b] * feature_size, w1, row)
        _bias_relu(row, b1[bias_key[b]], extra, extra_key, b)
        s = symbol[b]
        _own_logits(row, w2t, s, b2, logit)
        out[b] = _softmax_draw(logit, u[b], probs_out, chosen_out, b)


@nb.njit(cache=True, nogil=True)
def fused_dense(features, offset_key, w1, b1, bias_key, extra, extra_key, w2t, b2, symbol, u, out, probs_out,
                chosen_out):
    """:func:`fused_sparse` for dense rows (the maze): first layer
    ``features[b] @ w1[offset_key[b]*F : offset_key[b]*F + F]`` (the zero features skipped)."""
    feature_size = features.shape[1]
    hidden = w1.shape[1]
    row = np.empty(hidden, np.float32)
    logit = np.empty(b2.shape[1], np.float64)
    for b in range(features.shape[0]):
        for h in range(hidden):
            row[h] = 0.0
        base_f = offset_key[b] * feature_size
        for f in range(feature_size):
            v = features[b, f]
            if v != 0.0:
                for h in range(hidden):
                    row[h] += v * w1[base_f + f, h]
        _bias_relu(row, b1[bias_key[b]], extra, extra_key, b)
        _own_logits(row, w2t, symbol[b], b2, logit)
        out[b] = _softmax_draw(logit, u[b], probs_out, chosen_out, b)


# --- the agents' side -------------------------------------------------------------------------

_NO_ROWS_F32 = np.zeros((0, 1), np.float32)
_NO_CHOSEN = np.zeros(0, np.float32)
_NO_KEYS = np.zeros(1, np.int64)


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().numpy()


class SamplerForward:
    """Forward + draw of one discrete agent on the sampler's rows (see the module docstring).

    ``policy`` is a :class:`~sketchrl.agents.modular.SymbolMLPs` (or its joint
    subclass); ``per_symbol``: True for the modular/independent stack (S
    subpolicies keyed by ``obs.symbol``), False for the joint MLP (one symbol,
    plus the per-task sketch term ``sketch_code @ w1[F:]``). Call it with an
    :class:`ObsBatch` of torch views over the sampler's buffers, the row
    uniforms (float32 (B,)) and the int64 action row to fill; ``chosen`` (float32
    (B,), optional) receives each drawn action's probability.
    """

    def __init__(self, policy: torch.nn.Module, per_symbol: bool, fused: bool, feature_size: int):
        self.policy = policy
        self.per_symbol = per_symbol
        self.fused = fused
        self.feature_size = feature_size  # the world's features (the joint MLP's w1 also has sketch rows)
        self._rows = -1

    def _buffers(self, rows: int, hidden: int, width: int, actions: int) -> None:
        # torch-allocated (its 64-byte alignment), so torch.mm rounds exactly as on its own tensors
        self._h = torch.empty(rows, hidden)
        self._every = torch.empty(rows, width)
        self._logits = torch.empty(rows, actions)
        self._probs = torch.empty(rows, actions)
        self._zero = np.zeros(rows, np.int64)
        self._w2t = np.empty((width // actions, actions, hidden), np.float32)
        self._rows = rows

    def __call__(self, obs: ObsBatch, u: np.ndarray, out: np.ndarray, chosen: np.ndarray | None = None) -> None:
        p = self.policy
        rows = len(obs)
        symbol = obs.symbol.numpy() if self.per_symbol else None
        if rows != self._rows:
            self._buffers(rows, p.hidden, p.w2.shape[1], p.num_actions)
        w1, b1, b2 = _np(p.w1), _np(p.b1), _np(p.b2)
        chosen_out = _NO_CHOSEN if chosen is None else chosen
        if self.fused:  # (S, A, H): each symbol's second layer by action (a 24 KB copy per step)
            w2t = self._w2t
            np.copyto(w2t, _np(p.w2).reshape(p.hidden, -1, p.num_actions).transpose(1, 2, 0))
        if self.per_symbol:
            key, extra, extra_key = symbol, _NO_ROWS_F32, _NO_KEYS
        else:
            f = self.feature_size
            key, extra_key = self._zero, obs.task.numpy()
            with torch.no_grad():
                extra = _np(p.sketch_code @ p.w1[f:])
        if obs.sparse:
            idx, val, cnt = obs.active_indices.numpy(), obs.active_values.numpy(), obs.active_counts.numpy()
            if self.fused:
                fused_sparse(idx, val, cnt, key, self.feature_size, w1, b1, key, extra, extra_key, w2t, b2,
                             symbol if self.per_symbol else self._zero, u, out, _NO_ROWS_F32, chosen_out)
                return
            hidden_sparse(idx, val, cnt, key, self.feature_size, w1, b1, key, extra, extra_key, self._h.numpy())
            h = self._h
        elif self.fused:
            fused_dense(obs.features.numpy(), key, w1, b1, key, extra, extra_key, w2t, b2,
                        symbol if self.per_symbol else self._zero, u, out, _NO_ROWS_F32, chosen_out)
            return
        else:
            with torch.no_grad():
                h = p.hidden_layer(obs)
        with torch.no_grad():
            torch.mm(h, p.w2, out=self._every)
        if self.per_symbol:
            gather_bias(self._every.numpy(), symbol, p.num_actions, b2, self._logits.numpy())
        else:
            gather_bias(self._every.numpy(), self._zero, p.num_actions, b2, self._logits.numpy())
        torch._softmax(self._logits, 1, False, out=self._probs)
        probs = self._probs.numpy()
        draw_from_probs(probs, u, out)
        if chosen is not None:
            chosen[:] = probs[np.arange(rows), out]
