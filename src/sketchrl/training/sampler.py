"""Samplers: they run the agent in environments and hand the learner batches.

:class:`Sampler` is the interface the trainer uses (a Ray-backed sampler can
replace the local one); :class:`LockstepSampler` steps N copies of a
:class:`~sketchrl.sketch.SketchVecEnv` together in this process, whatever the
agent's action kind: the agent's :class:`~sketchrl.agents.policy.PolicyOutput`
draws the actions and converts them for the env.

Per step the lockstep sampler does one observation write for all N copies, one
agent forward, one draw and one env step; every buffer is allocated once.
With ``record_behaviour`` it also keeps the probability the sampling
policy gave each drawn action (``Batch.behaviour_prob``, for the learner's
off-policy correction). Steps go into a ring buffer (slot = global step % capacity, column = env
copy). A batch holds every transition of the episodes that *completed* during
the call (at least ``min_transitions`` of them); episodes still running carry
over to the next call.

The policy forward + draw (``forward``): ``fused`` (default) and ``exact`` use
the agent's ``sampler_forward`` when it has one (numba kernels over the
learner's weights, :mod:`sketchrl.agents.sampler_forward`; ``exact`` draws the
same actions as the torch path bit for bit, ``fused`` is one kernel and agrees
to float32 rounding); ``torch`` always goes through
:meth:`Agent.forward_policy` and :meth:`PolicyOutput.sample`. Every path draws
its uniforms from the same generator in the same amounts.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from sketchrl.agents.base import Agent, ObsBatch
from sketchrl.agents.policy import CategoricalStop, PolicyOutput
from sketchrl.agents.stateful import StatefulAgent
from sketchrl.sketch import SketchVecEnv
from sketchrl.training.config import SAMPLER_FORWARDS
from sketchrl.training.observations import ObsBuffer
from sketchrl.training.returns import gather_episodes


@dataclass
class Batch:
    """Transitions of completed episodes, ready for the learner (torch tensors).

    Episodes are contiguous and in time order.
    """

    obs: ObsBatch
    #: the actions in the agent's PolicyOutput form (B, *action_shape)
    action: torch.Tensor
    returns: torch.Tensor  # float32 (B,)
    #: False where the step's STOP was forced (left out of the actor loss)
    actor_mask: torch.Tensor  # bool (B,)
    #: per completed episode: task index, undiscounted reward sum, length
    episode_task: np.ndarray
    episode_reward: np.ndarray
    episode_length: np.ndarray
    #: the reward of each transition, float32 (B,)
    reward: torch.Tensor | None = None
    #: per completed episode: True if its final STOP came with the goal met (StepResult.completed)
    episode_completed: np.ndarray | None = None
    #: a stateful agent's per-step record, int64 (B, agent.record_width) (None for other agents)
    record: torch.Tensor | None = None
    #: the probability the sampling policy gave each transition's action, float32 (B,)
    #: (recorded when the sampler's ``record_behaviour`` is set; None otherwise)
    behaviour_prob: torch.Tensor | None = None

    @property
    def num_transitions(self) -> int:
        return int(self.action.shape[0])

    @property
    def num_episodes(self) -> int:
        return int(self.episode_task.shape[0])


class Sampler(Protocol):
    """What the trainer needs from a sampler."""

    timers: Timers

    def set_task_weights(self, tasks: list[str], weights: list[float]) -> None:
        """Draw the tasks of episodes started from now on with these weights."""

    def restart(self, seed: int, key: int = 0) -> None:
        """Drop running episodes and start fresh ones, env streams seeded from ``(seed, key)``."""

    def sample(self, agent: Agent, min_transitions: int) -> Batch:
        """At least ``min_transitions`` transitions of episodes completed under ``agent``."""


def env_seeds(seed: int, key: int, n: int) -> np.ndarray:
    """``n`` env seeds derived from the run seed and a key (e.g. the round)."""
    state = np.random.SeedSequence([int(seed), int(key)]).generate_state(n, np.uint64)
    return (state >> np.uint64(1)).astype(np.int64)


@dataclass
class Timers:
    """Seconds spent per phase (accumulated until :meth:`reset`)."""

    env: float = 0.0
    forward: float = 0.0
    batch: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return {"sample_env": self.env, "sample_forward": self.forward, "sample_batch": self.batch}

    def reset(self) -> None:
        self.env = self.forward = self.batch = 0.0


class LockstepSampler:
    """N copies of a sketch env stepped in lockstep under one agent forward per step.

    ``sparse``: feed sparse features when the world offers them (the agent must
    accept them). The action buffer takes the shape of the first agent's
    policy output. ``forward``: one of :data:`SAMPLER_FORWARDS` (module docstring).
    """

    def __init__(self, env: SketchVecEnv, generator: torch.Generator, gamma: float,
                 min_transitions: int, sparse: bool = True, forward: str = "fused", record_behaviour: bool = False):
        if forward not in SAMPLER_FORWARDS:
            raise ValueError(f"sampler forward must be one of {', '.join(SAMPLER_FORWARDS)}, got {forward!r}")
        self.forward = forward
        self.env = env
        self.world = env.world
        self.generator = generator
        self.gamma = float(gamma)
        n = self.n = env.num_envs
        self.cap = cap = 2 * env.max_steps + math.ceil(min_transitions / n) + 2
        self.obs = ObsBuffer(env, cap, sparse)
        self.sparse = self.obs.sparse
        self.rew_buf = np.zeros((cap, n), np.float32)
        self.forced_buf = np.zeros((cap, n), bool)
        self.completed_buf = np.zeros((cap, n), bool)
        self.act_buf: np.ndarray | None = None
        self._t_act: torch.Tensor | None = None
        self.g = 0  # global step counter
        self.ep_start = np.zeros(n, np.int64)
        self.timers = Timers()
        self._started = False
        #: a stateful agent's per-step records (allocated on first use)
        self.rec_buf: np.ndarray | None = None
        self._stateful: StatefulAgent | None = None
        self._fresh = True  # a stateful agent's memory must be reset before the next step
        self._u = torch.empty(n, 1)  # one uniform per row and step, as sample_categorical draws them
        self._u_np = self._u.numpy().reshape(n)
        self._fast = None
        self._fast_agent: Agent | None = None
        #: the sampling policy's probability of every drawn action (Batch.behaviour_prob), if recorded
        self.record_behaviour = bool(record_behaviour)
        self.prob_buf = np.ones((cap, n), np.float32) if record_behaviour else None

    # --- control -----------------------------------------------------------
    def set_task_weights(self, tasks: list[str], weights: list[float]) -> None:
        self.env.set_task_weights(tasks, weights)

    def restart(self, seed: int, key: int = 0) -> None:
        self.env.reset(seed=env_seeds(seed, key, self.n))
        self.g = 0
        self.ep_start[:] = 0
        self._started = True
        self._fresh = True

    # --- one step --------------------------------------------------------------
    def _action_buffer(self, head: PolicyOutput) -> torch.Tensor:
        shape = (self.cap, self.n, *head.action_shape)
        if self._t_act is None or self._t_act.shape != shape or self._t_act.dtype != head.action_dtype:
            self._t_act = torch.zeros(shape, dtype=head.action_dtype)
            self.act_buf = self._t_act.numpy()
        return self._t_act

    def _fast_forward(self, agent: Agent):
        """The agent's numba forward + draw for this sampler's path, or None (torch path)."""
        if agent is not self._fast_agent:
            make = getattr(agent, "sampler_forward", None)
            usable = (make is not None and self.forward != "torch"
                      and type(agent.policy_output) is CategoricalStop)
            self._fast = make(fused=self.forward == "fused") if usable else None
            self._fast_agent = agent
        return self._fast

    def _act(self, agent: Agent, slot: int):
        head = agent.policy_output
        fast = self._fast
        chosen = None if self.prob_buf is None else self.prob_buf[slot]
        if fast is not None:
            torch.rand(self.n, 1, generator=self.generator, out=self._u)
            fast(self.obs.view(slot), self._u_np, self.act_buf[slot], chosen)
            return head.env_action(self.act_buf[slot])
        params = agent.forward_policy(self.obs.view(slot))
        head.sample(params, self.generator, out=self._t_act[slot])
        if chosen is not None:
            chosen[:] = head.log_prob(params, self._t_act[slot]).exp().numpy()
        return head.env_action(self.act_buf[slot])

    def _act_stateful(self, agent: StatefulAgent, slot: int):
        """A stateful agent's step: it acts from its memory and files its record."""
        action = agent.act(self.obs.view(slot), self.generator)
        self._t_act[slot].copy_(action)
        self.rec_buf[slot] = agent.record
        return agent.policy_output.env_action(self.act_buf[slot])

    def _begin_stateful(self, agent: StatefulAgent) -> None:
        width = agent.record_width
        if self.rec_buf is None or self.rec_buf.shape[2] != width:
            self.rec_buf = np.zeros((self.cap, self.n, width), np.int64)
        if self._fresh:
            agent.reset_memory(self.n)
            self._fresh = False

    def _build(self, envs: np.ndarray, starts: np.ndarray, ends: np.ndarray, total: int) -> Batch:
        slots = np.empty(total, np.int64)
        cols = np.empty(total, np.int64)
        returns = np.empty(total, np.float32)
        ep_reward = np.empty(envs.shape[0], np.float64)
        gather_episodes(envs, starts, ends, self.cap, self.rew_buf, self.gamma, slots, cols, returns, ep_reward)
        return Batch(
            obs=self.obs.gather(slots, cols),
            action=torch.from_numpy(self.act_buf[slots, cols]),
            returns=torch.from_numpy(returns),
            actor_mask=torch.from_numpy(~self.forced_buf[slots, cols]),
            episode_task=self.obs.task[starts % self.cap, envs],
            episode_reward=ep_reward,
            episode_length=ends - starts + 1,
            reward=torch.from_numpy(self.rew_buf[slots, cols]),
            episode_completed=self.completed_buf[ends % self.cap, envs],
            record=None if self._stateful is None else torch.from_numpy(self.rec_buf[slots, cols]),
            behaviour_prob=None if self.prob_buf is None else torch.from_numpy(self.prob_buf[slots, cols]),
        )

    # --- sampling --------------------------------------------------------------
    @torch.no_grad()
    def sample(self, agent: Agent, min_transitions: int) -> Batch:
        if not self._started:
            raise RuntimeError("call restart(seed) before sample()")
        self._action_buffer(agent.policy_output)
        stateful = self._stateful = agent if isinstance(agent, StatefulAgent) else None
        if stateful is not None:
            self._begin_stateful(stateful)
        if self.record_behaviour and (stateful is not None or not isinstance(agent.policy_output, CategoricalStop)):
            raise ValueError(f"the sampler records behaviour probabilities for discrete stateless agents; "
                             f"agent {agent.name!r} is not one (--off-policy-correction none)")
        self._fast_forward(agent)
        env, cap, clock = self.env, self.cap, time.perf_counter
        done_envs: list[np.ndarray] = []
        done_starts: list[np.ndarray] = []
        done_ends: list[np.ndarray] = []
        collected = 0
        t_env = t_fwd = 0.0
        while collected < min_transitions:
            t0 = clock()
            slot = self.g % cap
            if self.g - int(self.ep_start.min()) >= cap:
                raise RuntimeError("sampler ring buffer overflow (an episode outlived the buffer)")
            self.obs.write(env, slot)
            t1 = clock()
            actions = self._act(agent, slot) if stateful is None else self._act_stateful(stateful, slot)
            t2 = clock()
            res = env.step(actions)
            self.rew_buf[slot] = res.reward
            self.forced_buf[slot] = res.forced
            self.completed_buf[slot] = res.completed
            done = res.terminated | res.truncated
            if stateful is not None:
                stateful.after_step(actions, res.forced)
            if done.any():
                ids = np.flatnonzero(done)
                starts = self.ep_start[ids]
                done_envs.append(ids)
                done_starts.append(starts.copy())
                done_ends.append(np.full(ids.shape[0], self.g, np.int64))
                collected += int((self.g + 1 - starts).sum())
                self.ep_start[ids] = self.g + 1
                env.restart(done)
                if stateful is not None:
                    stateful.begin_episodes(done)
            self.g += 1
            t3 = clock()
            t_env += (t1 - t0) + (t3 - t2)
            t_fwd += t2 - t1
        t0 = clock()
        batch = self._build(np.concatenate(done_envs), np.concatenate(done_starts), np.concatenate(done_ends), collected)
        self.timers.env += t_env
        self.timers.forward += t_fwd
        self.timers.batch += clock() - t0
        return batch
