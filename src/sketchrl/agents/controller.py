"""A high-level controller: Q-learning over a set of learned skills (docs/paper.md section 7).

The adaptation experiment gives a new task no sketch; a controller learns which
skill (a learned subpolicy that ends itself with STOP) to run next. As the
authors ran it, the controller is

* a **linear Q** per task over the world's features, one value per skill plus
  a "terminate episode" choice (:class:`LinearQ`); terminate is not allowed at
  an episode's first decision;
* trained by one-step Q-learning per *decision* (SMDP: no discount inside a
  skill): target ``r + 0.8 * max_c Q_target(s', c)`` (:func:`q_targets`), the
  target copy synced every 100 Q steps, RMSProp 0.001, batches of 2000 drawn
  with replacement (:func:`q_step`);
* exploring epsilon-greedily with ``epsilon = 0.2 * max(1 - iteration / 2000, 0.5)``
  (:func:`epsilon`, :func:`choose`);
* replaying the last 50k decisions plus the last 5k from successful episodes
  (:class:`DecisionReplay`).

The Q starts at zero by default (``QSettings.init = "zeros"``), and ties are
broken at random, so an untrained controller chooses uniformly and Q stays
exactly zero until a reward is seen. ``init = "unit-scaling"`` draws the
weights as the authors' code draws its linear layers (their unit-scaling
initialisation, zero biases): a random linear Q whose greedy choices depend on
the state from the first decision, and whose max keeps the targets off zero
before any reward.

The pieces are separate small functions so another Q-learner over options
(option-critic) can share them. Nothing here imports :mod:`sketchrl.training`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from sketchrl.agents.config import Q_INITS
from sketchrl.agents.critic import unit_scaling_uniform

#: the name of the controller's last choice
TERMINATE = "terminate episode"


@dataclass(frozen=True)
class QSettings:
    """The controller's Q-learning settings (defaults: the authors')."""

    discount: float = 0.8
    target_sync: int = 100
    lr: float = 0.001
    batch: int = 2000
    epsilon_start: float = 0.2
    epsilon_horizon: int = 2000
    epsilon_floor: float = 0.5
    replay: int = 50_000
    replay_good: int = 5_000
    #: decisions in the replay before the first Q step
    warmup: int = 2000
    #: the Q's initial weights, one of :data:`Q_INITS`
    init: str = "zeros"

    def validate(self) -> QSettings:
        for name in ("target_sync", "batch", "epsilon_horizon", "replay", "replay_good"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"controller: {name} must be >= 1, got {getattr(self, name)!r}")
        if not 0 <= self.discount <= 1:
            raise ValueError(f"controller: discount must be in [0, 1], got {self.discount!r}")
        if self.lr <= 0:
            raise ValueError(f"controller: lr must be > 0, got {self.lr!r}")
        if not 0 <= self.epsilon_start <= 1 or not 0 <= self.epsilon_floor <= 1:
            raise ValueError("controller: epsilon_start and epsilon_floor must be in [0, 1]")
        if self.init not in Q_INITS:
            raise ValueError(f"controller: init must be one of {', '.join(Q_INITS)}, got {self.init!r}")
        return self


def epsilon(iteration: int, settings: QSettings = QSettings()) -> float:
    """``start * max(1 - iteration / horizon, floor)``: 0.2 falling to 0.1 over 1000 iterations."""
    s = settings
    return float(s.epsilon_start * max(1.0 - iteration / s.epsilon_horizon, s.epsilon_floor))


class LinearQ(nn.Module):
    """One linear Q per task over the features: ``Q[t](s) = s @ W[t] + b[t]``, ``num_choices`` values.

    The last choice is :data:`TERMINATE`; the others are the skills.
    """

    def __init__(self, num_tasks: int, feature_size: int, num_choices: int, init: str = "zeros", seed: int = 0):
        super().__init__()
        self.num_tasks, self.feature_size, self.num_choices = num_tasks, feature_size, num_choices
        if init not in Q_INITS:
            raise ValueError(f"LinearQ: init must be one of {', '.join(Q_INITS)}, got {init!r}")
        shape = (feature_size, num_tasks * num_choices)
        self.weight = nn.Parameter(torch.zeros(shape) if init == "zeros"
                                   else unit_scaling_uniform(shape, feature_size, seed, dtype=torch.float64))
        self.bias = nn.Parameter(torch.zeros(num_tasks * num_choices))

    def forward(self, task: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """(B, num_choices) Q values of each row's own task."""
        all_q = (features @ self.weight + self.bias).view(-1, self.num_tasks, self.num_choices)
        return all_q[torch.arange(all_q.shape[0]), task]


def choose(q_values: torch.Tensor, first: np.ndarray, eps: float, generator: torch.Generator) -> np.ndarray:
    """Epsilon-greedy choices (B,), ties broken at random; terminate (the last choice) barred where ``first``."""
    q = q_values.detach().clone()
    b, c = q.shape
    first_t = torch.from_numpy(np.asarray(first, bool))
    q[first_t, c - 1] = -torch.inf
    noise = torch.rand(b, c, generator=generator) * 1e-6  # random tie-break
    greedy = torch.argmax(q + noise, dim=1)
    allowed = torch.full((b,), c, dtype=torch.int64) - first_t.to(torch.int64)
    uniform = (torch.rand(b, generator=generator) * allowed).to(torch.int64).clamp(max=c - 1)
    explore = torch.rand(b, generator=generator) < eps
    return torch.where(explore, uniform, greedy).numpy()


def q_targets(target_q: LinearQ, task: torch.Tensor, next_features: torch.Tensor, reward: torch.Tensor,
              done: torch.Tensor, discount: float) -> torch.Tensor:
    """``r + discount * (1 - done) * max_c Q_target(s', c)`` (no gradient)."""
    with torch.no_grad():
        best = target_q(task, next_features).max(dim=1).values
        return reward + discount * (~done).to(reward.dtype) * best


def q_step(q: LinearQ, target_q: LinearQ, optimizer: torch.optim.Optimizer, batch: dict[str, torch.Tensor],
           discount: float) -> float:
    """One gradient step on ``mean((target - Q(s, a))^2)``; returns the loss."""
    target = q_targets(target_q, batch["task"], batch["next_features"], batch["reward"], batch["done"], discount)
    chosen = q(batch["task"], batch["features"]).gather(1, batch["choice"][:, None]).squeeze(1)
    loss = ((target - chosen) ** 2).mean()
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(loss.item())


def sync_target(q: LinearQ, target_q: LinearQ) -> None:
    target_q.load_state_dict(q.state_dict())


class _Ring:
    """A fixed-size FIFO of decision transitions (states stored as float16: the worlds' features are small integers)."""

    def __init__(self, capacity: int, feature_size: int):
        self.capacity = capacity
        self.task = np.zeros(capacity, np.int64)
        self.features = np.zeros((capacity, feature_size), np.float16)
        self.choice = np.zeros(capacity, np.int64)
        self.reward = np.zeros(capacity, np.float32)
        self.next_features = np.zeros((capacity, feature_size), np.float16)
        self.done = np.zeros(capacity, bool)
        self.size = 0
        self.head = 0

    FIELDS = ("task", "features", "choice", "reward", "next_features", "done")

    def push(self, rows: dict[str, np.ndarray]) -> None:
        n = len(rows["task"])
        if n > self.capacity:
            rows = {k: v[-self.capacity:] for k, v in rows.items()}
            n = self.capacity
        at = (self.head + np.arange(n)) % self.capacity
        for k in self.FIELDS:
            getattr(self, k)[at] = rows[k]
        self.head = int((self.head + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def state_dict(self) -> dict[str, Any]:
        # slots 0..size-1 as they lie (a ring that has not wrapped has head == size), so a restored
        # ring draws the same rows for the same indices
        n = self.size
        return {"size": n, "head": self.head,
                **{k: torch.from_numpy(np.ascontiguousarray(getattr(self, k)[:n])) for k in self.FIELDS}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = int(state["size"])
        self.size, self.head = n, int(state["head"])
        for k in self.FIELDS:
            getattr(self, k)[:n] = state[k].numpy()


class DecisionReplay:
    """The last ``replay`` decisions plus the last ``replay_good`` of successful episodes.

    A batch is drawn uniformly with replacement from the two concatenated (so
    successful decisions, present in both, are drawn more often).
    """

    def __init__(self, feature_size: int, settings: QSettings = QSettings()):
        self.all = _Ring(settings.replay, feature_size)
        self.good = _Ring(settings.replay_good, feature_size)

    def __len__(self) -> int:
        return self.all.size + self.good.size

    def push_episode(self, rows: dict[str, np.ndarray], success: bool) -> None:
        """One episode's decisions, in order."""
        self.all.push(rows)
        if success:
            self.good.push(rows)

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        pick = rng.integers(0, len(self), size=n)
        in_all = pick < self.all.size
        out: dict[str, torch.Tensor] = {}
        for k in _Ring.FIELDS:
            a, g = getattr(self.all, k), getattr(self.good, k)
            rows = np.where(in_all[:, None] if a.ndim == 2 else in_all,
                            a[np.where(in_all, pick, 0)], g[np.where(in_all, 0, pick - self.all.size)])
            t = torch.from_numpy(np.ascontiguousarray(rows))
            out[k] = t.float() if t.dtype == torch.float16 else t
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"all": self.all.state_dict(), "good": self.good.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.all.load_state_dict(state["all"])
        self.good.load_state_dict(state["good"])
