"""The authors' sampler (``--sampler episodes``): fresh episodes run to completion for every update.

The paper's authors (their ``trainers/curriculum.py``) fill an update like this:

* a *rollout* starts ``num_envs`` (they used 100) fresh episodes, tasks drawn
  with the round's weights, and steps them in lockstep under the current
  policy until every one has ended (the episode cap bounds it);
* their transitions are kept episode after episode, each episode last step
  first (their ``experience`` walks an episode backwards to sum its returns,
  appending as it goes), without the forced STOP steps (the authors' model
  keeps only the chosen actions; a forced STOP's reward still flows into the
  earlier steps' returns);
* rollouts repeat until at least ``batch_transitions`` transitions exist; the
  first ``batch_transitions`` are the batch and the rest are dropped. So the
  one episode the cut falls in keeps its *last* steps, those nearest its
  reward.

So every transition of a batch comes from the policy being updated (no policy
lag, unlike :class:`~sketchrl.training.sampler.LockstepSampler`, whose long
episodes span several updates), and no episode outlives its update, so nothing
carries over between calls.

Counting: :attr:`Batch.episode_task` / ``episode_reward`` / ``episode_length``
list *every* episode sampled for the update, including those whose
transitions were dropped, so the trainer's episode counter and per-task
rewards are the authors' (their log's ``[step]`` and task scores). The batch's
transitions therefore do not add up to ``episode_length`` (the update rule
``ppo``, which needs whole episodes, refuses this sampler). Every transition
is a chosen action, so ``actor_mask`` is all True and the learner's divisor is
exactly ``batch_transitions``, as the authors'.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from sketchrl.agents.base import Agent, ObsBatch
from sketchrl.agents.policy import PolicyOutput
from sketchrl.sketch import SketchVecEnv
from sketchrl.training.observations import ObsBuffer
from sketchrl.training.returns import gather_episodes
from sketchrl.training.sampler import Batch, Timers, env_seeds


def concat_obs(parts: list[ObsBatch]) -> ObsBatch:
    """One batch of the rows of ``parts`` in order (sparse rows padded to the widest part)."""
    if len(parts) == 1:
        return parts[0]
    task = torch.cat([p.task for p in parts])
    symbol = torch.cat([p.symbol for p in parts])
    if not parts[0].sparse:
        return ObsBatch(task, symbol, features=torch.cat([p.features for p in parts]))
    width = max(p.active_indices.shape[1] for p in parts)

    def pad(x: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.pad(x, (0, width - x.shape[1]))

    return ObsBatch(task, symbol, active_indices=torch.cat([pad(p.active_indices) for p in parts]),
                    active_values=torch.cat([pad(p.active_values) for p in parts]),
                    active_counts=torch.cat([p.active_counts for p in parts]))


def last_step_first(lengths: np.ndarray) -> np.ndarray:
    """The order that lists consecutive segments of ``lengths`` each backwards: [0, 1, 2 | 3, 4] -> [2, 1, 0, 4, 3]."""
    lengths = np.asarray(lengths, np.int64)
    ends = np.cumsum(lengths)
    segment = np.repeat(np.arange(lengths.shape[0]), lengths)
    index = np.arange(int(ends[-1]) if lengths.shape[0] else 0, dtype=np.int64)
    starts = ends - lengths
    return starts[segment] + ends[segment] - 1 - index


class EpisodeSampler:
    """Rollouts of ``env.num_envs`` fresh lockstep episodes; the first ``min_transitions`` chosen steps per batch.

    Implements the :class:`~sketchrl.training.sampler.Sampler` interface; see
    the module docstring for what a batch holds.
    """

    def __init__(self, env: SketchVecEnv, generator: torch.Generator, gamma: float,
                 min_transitions: int, sparse: bool = True):
        self.env = env
        self.generator = generator
        self.gamma = float(gamma)
        self.n = n = env.num_envs
        #: an episode lasts at most max_steps steps, so one slot per step of a rollout
        self.cap = cap = int(env.max_steps)
        self.obs = ObsBuffer(env, cap, sparse)
        self.sparse = self.obs.sparse
        self.rew_buf = np.zeros((cap, n), np.float32)
        self.forced_buf = np.zeros((cap, n), bool)
        self.act_buf: np.ndarray | None = None
        self._t_act: torch.Tensor | None = None
        self.timers = Timers()
        self._started = False
        self._fresh = False
        self._active = np.ones(n, bool)
        self._ends = np.zeros(n, np.int64)
        #: per copy: did its episode end completed (the goal met at the final STOP)
        self._completed = np.zeros(n, bool)

    # --- control -----------------------------------------------------------
    def set_task_weights(self, tasks: list[str], weights: list[float]) -> None:
        self.env.set_task_weights(tasks, weights)

    def restart(self, seed: int, key: int = 0) -> None:
        """Seed every copy's stream from ``(seed, key)``; the next rollout starts from these episodes."""
        self.env.reset(seed=env_seeds(seed, key, self.n))
        self._started = True
        self._fresh = True

    # --- one rollout ---------------------------------------------------------
    def _action_buffer(self, head: PolicyOutput) -> None:
        shape = (self.cap, self.n, *head.action_shape)
        if self._t_act is None or self._t_act.shape != shape or self._t_act.dtype != head.action_dtype:
            self._t_act = torch.zeros(shape, dtype=head.action_dtype)
            self.act_buf = self._t_act.numpy()

    def _rollout(self, agent: Agent) -> tuple[float, float]:
        """Run ``n`` fresh episodes to their end; fills the buffers, ``_ends`` and ``_completed``; returns
        (env, forward) seconds."""
        env, clock, head = self.env, time.perf_counter, agent.policy_output
        t0 = clock()
        if not self._fresh:
            env.restart(np.ones(self.n, bool))
        self._fresh = False
        active = self._active
        active[:] = True
        t_env, t_fwd = clock() - t0, 0.0
        t = 0
        while active.any():
            if t >= self.cap:
                raise RuntimeError(f"an episode ran past the env's max_steps ({self.cap})")
            t0 = clock()
            self.obs.write(env, t)
            t1 = clock()
            params = agent.forward_policy(self.obs.view(t))
            head.sample(params, self.generator, out=self._t_act[t])
            actions = head.env_action(self.act_buf[t])
            t2 = clock()
            res = env.step(actions, active)
            self.rew_buf[t] = res.reward
            self.forced_buf[t] = res.forced
            done = (res.terminated | res.truncated) & active
            self._ends[done] = t
            self._completed[done] = res.completed[done]
            active &= ~done
            t += 1
            t_env += (t1 - t0) + (clock() - t2)
            t_fwd += t2 - t1
        return t_env, t_fwd

    # --- sampling --------------------------------------------------------------
    @torch.no_grad()
    def sample(self, agent: Agent, min_transitions: int) -> Batch:
        """Rollouts until ``min_transitions`` chosen (non-forced) steps exist; the first that many are the batch."""
        if not self._started:
            raise RuntimeError("call restart(seed) before sample()")
        self._action_buffer(agent.policy_output)
        clock = time.perf_counter
        need = int(min_transitions)
        obs_parts: list[ObsBatch] = []
        act_parts, ret_parts, rew_parts = [], [], []
        ep_task, ep_reward, ep_length, ep_completed = [], [], [], []
        envs = np.arange(self.n, dtype=np.int64)
        starts = np.zeros(self.n, np.int64)
        while need > 0:
            t_env, t_fwd = self._rollout(agent)
            t0 = clock()
            ends = self._ends.copy()
            total = int((ends + 1).sum())
            slots = np.empty(total, np.int64)
            cols = np.empty(total, np.int64)
            returns = np.empty(total, np.float32)
            reward_sum = np.empty(self.n, np.float64)
            gather_episodes(envs, starts, ends, self.cap, self.rew_buf, self.gamma, slots, cols, returns, reward_sum)
            last_first = last_step_first(ends + 1)
            slots, cols, returns = slots[last_first], cols[last_first], returns[last_first]
            chosen = np.flatnonzero(~self.forced_buf[slots, cols])[:need]
            need -= chosen.shape[0]
            s, c = slots[chosen], cols[chosen]
            obs_parts.append(self.obs.gather(s, c))
            act_parts.append(torch.from_numpy(self.act_buf[s, c].copy()))
            ret_parts.append(torch.from_numpy(returns[chosen]))
            rew_parts.append(torch.from_numpy(self.rew_buf[s, c]))
            ep_task.append(self.obs.task[0].copy())
            ep_reward.append(reward_sum)
            ep_length.append(ends + 1)
            ep_completed.append(self._completed.copy())
            self.timers.env += t_env
            self.timers.forward += t_fwd
            self.timers.batch += clock() - t0
        t0 = clock()
        count = sum(a.shape[0] for a in act_parts)
        batch = Batch(
            obs=concat_obs(obs_parts),
            action=torch.cat(act_parts),
            returns=torch.cat(ret_parts),
            actor_mask=torch.ones(count, dtype=torch.bool),
            episode_task=np.concatenate(ep_task),
            episode_reward=np.concatenate(ep_reward),
            episode_length=np.concatenate(ep_length),
            episode_completed=np.concatenate(ep_completed),
            reward=torch.cat(rew_parts),
        )
        self.timers.batch += clock() - t0
        return batch
