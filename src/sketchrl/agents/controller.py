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

Where the replay lives is a setting (``QSettings.replay_scope``). ``shared``:
one replay for every task and one Q step (a batch of 2000 drawn across the
tasks) per iteration of the trainer. ``per-task``: the layout of the authors'
``ReflexMetaModel`` (one Q-learner per task, in the experiment branches of
their repository): each task keeps its own 50k + 5k decisions
(:class:`PerTaskReplay`) and takes its own step on its own 2000 decisions
(:func:`q_step_per_task`) once per ``step_episodes`` (100) finished episodes,
their rollout. The difference matters for a rare task: its few successful
episodes stay in its own replay and fill its whole batch, where in a shared
one the easy tasks' successes push them out within a few iterations.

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

from sketchrl.agents.config import CONTROLLER_REPLAYS, Q_INITS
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
    #: one of :data:`CONTROLLER_REPLAYS` (module docstring)
    replay_scope: str = "shared"
    #: per-task: finished episodes between the Q steps (the authors' rollout of 100 episodes)
    step_episodes: int = 100

    def validate(self) -> QSettings:
        for name in ("target_sync", "batch", "epsilon_horizon", "replay", "replay_good", "step_episodes"):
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
        if self.replay_scope not in CONTROLLER_REPLAYS:
            raise ValueError(f"controller: replay_scope must be one of {', '.join(CONTROLLER_REPLAYS)}, "
                             f"got {self.replay_scope!r}")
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

    def forward_sparse(self, tasks: torch.Tensor, index: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
        """(T', B, num_choices): block ``k`` of rows through task ``tasks[k]``'s Q alone; each row given by its
        nonzero features, ``index`` / ``value`` (T', B, W), padded with value 0 (:class:`PerTaskReplay`)."""
        t, b, w = index.shape
        weight = self.weight.view(self.feature_size, self.num_tasks, self.num_choices)[:, tasks]
        flat = weight.permute(1, 0, 2).reshape(t * self.feature_size, self.num_choices)
        offset = (torch.arange(t) * self.feature_size).view(t, 1, 1)
        out = nn.functional.embedding_bag((index + offset).view(t * b, w), flat,
                                          per_sample_weights=value.view(t * b, w), mode="sum")
        return out.view(t, b, self.num_choices) + self.bias.view(self.num_tasks, self.num_choices)[tasks][:, None]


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


def q_step_per_task(q: LinearQ, target_q: LinearQ, optimizer: torch.optim.Optimizer, tasks: torch.Tensor,
                    batch: dict[str, torch.Tensor], discount: float) -> float:
    """One gradient step on the sum over ``tasks`` of each task's ``mean((target - Q(s, a))^2)`` over its own
    block of ``batch`` (:meth:`PerTaskReplay.sample`: fields stacked (T', B, ...), the states as their nonzero
    features); returns the mean loss per task.

    The tasks' parameters are disjoint and RMSProp works elementwise, so this is one step of each task's own
    Q-learner on its own batch, as the authors' per-task learners take them. The gradient of the linear Q is
    written directly (``2 (Q - target) / B`` times each nonzero feature, added at its row and the chosen
    column): autograd's scatter through the sparse rows is ~20x slower, and this step runs for every task
    every 100 episodes.
    """
    t, b = batch["choice"].shape
    with torch.no_grad():
        best = target_q.forward_sparse(tasks, batch["next_index"], batch["next_value"]).max(dim=2).values
        target = batch["reward"] + discount * (~batch["done"]).to(batch["reward"].dtype) * best
        values = q.forward_sparse(tasks, batch["index"], batch["value"])
        chosen = values.gather(2, batch["choice"][..., None]).squeeze(2)
        delta = chosen - target
        loss = float((delta ** 2).mean(dim=1).sum())
        column = tasks.view(t, 1) * q.num_choices + batch["choice"]  # (T', B) column of the chosen value
        scale = 2.0 * delta / b
        weight_grad = torch.zeros_like(q.weight).view(-1)
        flat = batch["index"] * q.weight.shape[1] + column[..., None]
        weight_grad.index_add_(0, flat.reshape(-1), (scale[..., None] * batch["value"]).reshape(-1))
        bias_grad = torch.zeros_like(q.bias).index_add_(0, column.reshape(-1), scale.reshape(-1))
    q.weight.grad = weight_grad.view_as(q.weight)
    q.bias.grad = bias_grad
    optimizer.step()
    return loss / t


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


class _SparseRing:
    """A FIFO of decisions whose states are kept as their nonzero features (index, value), padded with
    value 0 to the widest row pushed so far (craft's 1076 features have ~25-60 nonzeros)."""

    FIELDS = ("task", "choice", "reward", "done", "index", "value", "next_index", "next_value")

    def __init__(self, capacity: int):
        self.capacity = capacity
        self.task = np.zeros(capacity, np.int64)
        self.choice = np.zeros(capacity, np.int64)
        self.reward = np.zeros(capacity, np.float32)
        self.done = np.zeros(capacity, bool)
        self.width = 1
        self.index, self.next_index = (np.zeros((capacity, 1), np.int32) for _ in range(2))
        self.value, self.next_value = (np.zeros((capacity, 1), np.float32) for _ in range(2))
        self.size = self.head = 0

    def _widen(self, width: int) -> None:
        for name in ("index", "value", "next_index", "next_value"):
            old = getattr(self, name)
            setattr(self, name, np.pad(old, ((0, 0), (0, width - self.width))))
        self.width = width

    @staticmethod
    def _nonzero(rows: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
        n = rows.shape[0]
        r, c = np.nonzero(rows)
        slot = np.arange(r.size) - np.searchsorted(r, r)  # position of each nonzero within its row
        index, value = np.zeros((n, width), np.int32), np.zeros((n, width), np.float32)
        index[r, slot], value[r, slot] = c, rows[r, c]
        return index, value

    def push(self, rows: dict[str, np.ndarray]) -> None:
        n = len(rows["task"])
        if n > self.capacity:
            rows = {k: v[-self.capacity:] for k, v in rows.items()}
            n = self.capacity
        need = int(max(np.count_nonzero(rows["features"], axis=1).max(initial=0),
                       np.count_nonzero(rows["next_features"], axis=1).max(initial=0)))
        if need > self.width:
            self._widen(need)
        at = (self.head + np.arange(n)) % self.capacity
        for k in ("task", "choice", "reward", "done"):
            getattr(self, k)[at] = rows[k]
        self.index[at], self.value[at] = self._nonzero(rows["features"], self.width)
        self.next_index[at], self.next_value[at] = self._nonzero(rows["next_features"], self.width)
        self.head = int((self.head + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def state_dict(self) -> dict[str, Any]:
        n = self.size  # slots 0..size-1 as they lie, as _Ring keeps them
        return {"size": n, "head": self.head, "width": self.width,
                **{k: torch.from_numpy(np.ascontiguousarray(getattr(self, k)[:n])) for k in self.FIELDS}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = int(state["size"])
        if int(state["width"]) > self.width:
            self._widen(int(state["width"]))
        self.size, self.head = n, int(state["head"])
        for k in self.FIELDS:
            getattr(self, k)[:n] = state[k].numpy()


class PerTaskReplay:
    """A replay per task (``replay_scope = "per-task"``), each the last ``replay`` decisions plus the last
    ``replay_good`` of successful episodes, drawn from like :class:`DecisionReplay`: an episode's decisions go
    to its task's replay, and each task's batch is drawn from its own. States are kept sparse
    (:class:`_SparseRing`), for :func:`q_step_per_task`."""

    def __init__(self, num_tasks: int, feature_size: int, settings: QSettings = QSettings()):
        self.rings = [(_SparseRing(settings.replay), _SparseRing(settings.replay_good))
                      for _ in range(num_tasks)]

    def __len__(self) -> int:
        return sum(a.size + g.size for a, g in self.rings)

    def push_episode(self, rows: dict[str, np.ndarray], success: bool) -> None:
        """One episode's decisions, in order (all of one task)."""
        task = np.unique(rows["task"])
        if task.size != 1:
            raise ValueError(f"PerTaskReplay: an episode's decisions belong to one task, got tasks {task.tolist()}")
        every, good = self.rings[int(task[0])]
        every.push(rows)
        if success:
            good.push(rows)

    def sizes(self, task: int) -> tuple[int, int]:
        """(decisions of all episodes, of successful ones) in ``task``'s replay."""
        every, good = self.rings[task]
        return every.size, good.size

    def ready(self, warmup: int) -> list[int]:
        """The tasks whose replay holds at least ``warmup`` decisions (the authors' learner waits for a batch)."""
        return [t for t, (every, _) in enumerate(self.rings) if every.size >= warmup]

    def sample(self, tasks: list[int], n: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """``n`` decisions from each task's own replay, drawn uniformly with replacement from its two rings
        concatenated, stacked (len(tasks), n, ...) in the given order; states as ``index`` / ``value``."""
        width = max(ring.width for t in tasks for ring in self.rings[t])  # rings may be padded differently
        parts = []
        for t in tasks:
            every, good = self.rings[t]
            pick = rng.integers(0, every.size + good.size, size=n)
            in_all = pick < every.size
            part = {}
            for k in _SparseRing.FIELDS:
                a, g = getattr(every, k), getattr(good, k)
                if a.ndim == 1:
                    rows = np.where(in_all, a[np.where(in_all, pick, 0)], g[np.where(in_all, 0, pick - every.size)])
                else:
                    rows = np.zeros((n, width), a.dtype)
                    rows[in_all, : a.shape[1]] = a[pick[in_all]]
                    rows[~in_all, : g.shape[1]] = g[pick[~in_all] - every.size]
                part[k] = rows
            parts.append(part)
        out = {k: torch.from_numpy(np.stack([p[k] for p in parts])) for k in _SparseRing.FIELDS}
        out["index"], out["next_index"] = out["index"].long(), out["next_index"].long()
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"tasks": [{"all": a.state_dict(), "good": g.state_dict()} for a, g in self.rings]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if len(state["tasks"]) != len(self.rings):
            raise ValueError(f"PerTaskReplay: the checkpoint holds {len(state['tasks'])} task replays, "
                             f"this controller has {len(self.rings)} tasks")
        for (every, good), saved in zip(self.rings, state["tasks"], strict=True):
            every.load_state_dict(saved["all"])
            good.load_state_dict(saved["good"])
