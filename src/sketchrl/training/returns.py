"""Monte-Carlo returns of completed episodes, straight from the sampler's ring buffer.

An episode of env copy ``e`` that ran from global step ``start`` to ``end``
(inclusive) occupies slots ``start % cap ... end % cap`` of the buffer's column
``e``. Its returns are ``R_t = r_t + gamma * R_{t+1}`` with ``R_{end+1} = 0``:
the general discounted return, so worlds with per-step rewards work too; an
episode cut by the step cap is not bootstrapped (docs/paper.md section 6).
"""

from __future__ import annotations

import numba as nb
import numpy as np


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Returns of one episode's reward sequence (reference implementation, float64)."""
    out = np.zeros(len(rewards), np.float64)
    acc = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = float(rewards[t]) + gamma * acc
        out[t] = acc
    return out


@nb.njit(cache=True, nogil=True)
def gather_episodes(envs, starts, ends, cap, rewards, gamma, slot_out, env_out, return_out, episode_reward):
    """Fill the flat transition index (slot, env) and returns of every listed episode.

    Transitions are written episode after episode, in time order; returns the count.
    ``episode_reward[j]`` receives the undiscounted reward sum of episode j.
    """
    n = 0
    for j in range(envs.shape[0]):
        e = envs[j]
        length = ends[j] - starts[j] + 1
        acc = 0.0
        total = 0.0
        for k in range(length - 1, -1, -1):
            slot = (starts[j] + k) % cap
            r = rewards[slot, e]
            acc = r + gamma * acc
            total += r
            slot_out[n + k] = slot
            env_out[n + k] = e
            return_out[n + k] = acc
        episode_reward[j] = total
        n += length
    return n
