"""Distributed sampling: rollout workers as Ray actors, the learner on the driver.

:class:`RaySampler` implements the trainer's
:class:`~sketchrl.training.sampler.Sampler` interface. Each of its ``workers``
actors (:class:`RolloutWorker`) owns a
:class:`~sketchrl.training.sampler.LockstepSampler` over its own share of the
``num_envs`` world copies, its own copy of the agent and its own action
stream. Per update the driver puts the agent's weights into Ray's object store
once (``ray.put``), every worker samples at least ``ceil(D / workers)``
transitions of completed episodes under them, and the batches come back
through the object store and are concatenated (each worker's episodes stay
contiguous and in time order, as :class:`~sketchrl.training.sampler.Batch`
requires).

Seeds. Worker ``k`` restarts its copies each round from
``env_seeds(seed_k, round)``, with ``seed_0`` = the run seed and ``seed_k`` a
value derived from ``(seed, k)``; its action stream is a ``torch.Generator``
whose state travels with each call (out with the weights, back with the
batch). Worker 0's stream *is* the trainer's generator, the others' states are
kept here and saved in the checkpoint (:meth:`RaySampler.state_dict`). So with
one worker, each call does exactly what the local sampler does: same env
streams, same action draws, same batches, and the run's metrics and weights
are equal to a local run's for the same seed (``tests/test_ray_sampler.py``).
With ``workers`` > 1 the run is just as deterministic (and ``--resume`` as
exact) but draws other streams, like another seed.

Faults. Actors are created with ``max_restarts`` (Ray restarts a dead
actor's process); a call to a dead worker raises, and the sampler then
waits for the restarted actor (or, past Ray's restart budget, creates a new
one), gives it the round's task weights and fresh env streams (derived from
``(seed, worker, incarnation)``, so a replacement never replays the episodes
of the worker it replaces) and asks it again. The episodes the dead worker
had running or had finished inside the failed call are dropped: only batches
that came back are counted, each once. The round's fault counters go into the
metrics row (``sampler``: restarts, failed calls, episodes dropped) and
:attr:`RaySampler.ledger` can record the id of every episode delivered, to
check that none is counted twice.

Ray is an optional extra (``pip install sketchrl[ray]``); this module is the
only one that imports it, and only when a sampler is built.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from sketchrl.agents.base import Agent, ObsBatch
from sketchrl.rng import stream_seed
from sketchrl.training.config import TrainConfig
from sketchrl.training.sampler import Batch, LockstepSampler, Timers
from sketchrl.training.trainer import agent_class_for, build_agent_for, build_env

#: Ray restarts a dead worker's process this many times before the sampler makes a new actor
MAX_RESTARTS = 4
#: seconds to wait for a restarted worker to answer before replacing it with a new actor
RESTART_TIMEOUT_S = 120.0
#: seconds to wait for the workers to start (imports, world build, numba compile)
START_TIMEOUT_S = 600.0


class RayMissingError(ImportError, ValueError):
    """``--ray`` was given but ray cannot be imported (a ValueError too, so the CLI prints it as an error)."""


def import_ray() -> Any:
    """The ``ray`` module, or a :class:`RayMissingError` saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise RayMissingError(
            "--ray needs the ray package: pip install 'sketchrl[ray]' (or pip install ray); "
            f"it could not be imported ({e})") from None
    return ray


def connect(address: str, num_cpus: int | None = None) -> Any:
    """Join (or start) a Ray instance once per process; returns the ``ray`` module.

    ``address``: ``local`` starts a private instance on this machine (``num_cpus``
    CPUs, default all), ``auto`` joins the cluster this machine belongs to
    (``ray start``), anything else is passed to ``ray.init(address=...)``.
    """
    ray = import_ray()
    if ray.is_initialized():
        return ray
    os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    env = {k: v for k, v in os.environ.items()
           if k in ("PYTHONPATH", "NUMBA_CACHE_DIR", "MUJOCO_GL", "OMP_NUM_THREADS")}
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
    if address == "local":
        ray.init(num_cpus=num_cpus, runtime_env={"env_vars": env} if env else None, **kw)
    else:
        ray.init(address=address, **kw)
    return ray


def split_envs(num_envs: int, workers: int) -> list[int]:
    """How many env copies each worker steps: as even as possible, earlier workers one more."""
    base, extra = divmod(num_envs, workers)
    return [base + (1 if k < extra else 0) for k in range(workers)]


def worker_seed(seed: int, worker: int, incarnation: int = 0) -> int:
    """The seed of worker ``worker``'s env streams (the run seed for worker 0's first incarnation)."""
    if worker == 0 and incarnation == 0:
        return int(seed)
    return stream_seed(seed, 2, worker, incarnation)


def worker_generator_seed(seed: int, worker: int) -> int:
    """The seed of worker ``worker``'s action stream (worker 0 uses the trainer's generator)."""
    return stream_seed(seed, 3, worker)


class _TrackingSampler(LockstepSampler):
    """A lockstep sampler that also records which (env copy, start step) each batch episode was."""

    last_ids: np.ndarray = np.zeros((0, 2), np.int64)

    def _build(self, envs: np.ndarray, starts: np.ndarray, *rest: Any) -> Batch:
        self.last_ids = np.stack([envs, starts], axis=1).astype(np.int64)
        return super()._build(envs, starts, *rest)


class RolloutWorker:
    """One rollout worker: ``num_envs`` world copies, an agent copy, a lockstep sampler.

    A plain class (usable in-process); :class:`RaySampler` runs it as a Ray actor.
    """

    def __init__(self, config: dict[str, Any], index: int, num_envs: int, min_transitions: int):
        from sketchrl.threads import pin_threads

        self.config = cfg = TrainConfig.from_dict(config)
        self.index = index
        pin_threads(cfg.threads)
        cls = agent_class_for(cfg)
        self.env = build_env(cfg, num_envs, cls)
        self.agent = build_agent_for(cfg, self.env)
        self.generator = torch.Generator()
        self.sampler = _TrackingSampler(self.env, self.generator, cfg.gamma, min_transitions,
                                        sparse=cfg.sparse and cls.accepts_sparse)
        self.incarnation = 0

    def pid(self) -> int:
        return os.getpid()

    def start_round(self, tasks: list[str], weights: list[float], seed: int, key: int, incarnation: int) -> int:
        """Set the task weights and restart every copy from ``env_seeds(seed, key)``; returns the pid."""
        self.sampler.set_task_weights(tasks, weights)
        self.sampler.restart(seed, key)
        self.incarnation = incarnation
        return os.getpid()

    def sample(self, weights: dict[str, np.ndarray], generator_state: torch.Tensor,
               min_transitions: int) -> tuple[Batch, torch.Tensor, np.ndarray, dict[str, float]]:
        """A batch under ``weights``, drawing actions from ``generator_state``.

        Returns the batch, the generator's state after it, the (env copy, start
        step) of each episode, and the seconds spent (env, forward, batch, total
        wall time, and ``cpu``: this process's CPU time, all its threads).
        """
        t0, c0 = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():  # the object store's arrays are read-only; load_state_dict copies them
            warnings.simplefilter("ignore", UserWarning)
            self.agent.load_state_dict({k: torch.from_numpy(v) for k, v in weights.items()})
        self.generator.set_state(generator_state)
        self.sampler.timers.reset()
        batch = self.sampler.sample(self.agent, min_transitions)
        seconds = self.sampler.timers.as_dict()
        seconds["total"] = time.perf_counter() - t0
        seconds["cpu"] = time.process_time() - c0
        return batch, self.generator.get_state(), self.sampler.last_ids, seconds


def concat_obs(parts: list[ObsBatch]) -> ObsBatch:
    """Rows of several observation batches, in order (sparse widths padded with index 0, value 0)."""
    if len(parts) == 1:
        return parts[0]

    def cat(xs: list[torch.Tensor | None]) -> torch.Tensor | None:
        return None if xs[0] is None else torch.cat(xs)  # type: ignore[arg-type]

    def cat_padded(xs: list[torch.Tensor | None]) -> torch.Tensor | None:
        if xs[0] is None:
            return None
        width = max(x.shape[1] for x in xs)  # type: ignore[union-attr]
        return torch.cat([torch.nn.functional.pad(x, (0, width - x.shape[1])) for x in xs])  # type: ignore[union-attr]

    return ObsBatch(
        task=torch.cat([p.task for p in parts]), symbol=torch.cat([p.symbol for p in parts]),
        features=cat([p.features for p in parts]),
        active_indices=cat_padded([p.active_indices for p in parts]),
        active_values=cat_padded([p.active_values for p in parts]),
        active_counts=cat([p.active_counts for p in parts]) if all(p.active_counts is not None for p in parts) else None,
    )


def concat_batches(parts: list[Batch]) -> Batch:
    """One batch holding the episodes of ``parts`` in order."""
    if len(parts) == 1:
        return parts[0]
    rewards = [p.reward for p in parts]
    return Batch(
        obs=concat_obs([p.obs for p in parts]),
        action=torch.cat([p.action for p in parts]),
        returns=torch.cat([p.returns for p in parts]),
        actor_mask=torch.cat([p.actor_mask for p in parts]),
        episode_task=np.concatenate([p.episode_task for p in parts]),
        episode_reward=np.concatenate([p.episode_reward for p in parts]),
        episode_length=np.concatenate([p.episode_length for p in parts]),
        reward=None if any(r is None for r in rewards) else torch.cat(rewards),  # type: ignore[arg-type]
    )


@dataclass
class RayTimers(Timers):
    """The local sampler's timers (summed over workers: worker-seconds) plus the driver's Ray costs.

    ``wait``: the driver's wall time from sending the weights to holding every batch;
    ``overhead``: the part of it that is not the slowest worker's own sampling
    (object-store transfers, (de)serialisation, scheduling); ``concat``: joining the batches.
    """

    wait: float = 0.0
    overhead: float = 0.0
    concat: float = 0.0
    calls: int = 0
    #: CPU seconds of the workers' processes in their calls, and of the driver's in :meth:`RaySampler.sample`
    worker_cpu: float = 0.0
    driver_cpu: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return {**super().as_dict(), "sample_ray_wait": self.wait, "sample_ray_overhead": self.overhead,
                "sample_ray_concat": self.concat}

    def reset(self) -> None:
        super().reset()
        self.wait = self.overhead = self.concat = self.worker_cpu = self.driver_cpu = 0.0
        self.calls = 0


class RaySampler:
    """The :class:`~sketchrl.training.sampler.Sampler` interface over Ray rollout actors.

    Each worker rebuilds the agent's class, settings and worlds from ``config``
    (it receives only the weights); ``generator`` is the trainer's action
    stream, which worker 0 draws from; ``min_transitions`` (D) sizes the
    workers' ring buffers (each samples ``ceil(D / workers)`` per call).
    """

    def __init__(self, config: TrainConfig, generator: torch.Generator, min_transitions: int,
                 max_restarts: int = MAX_RESTARTS):
        if config.ray is None:
            raise ValueError("RaySampler needs config.ray (an address, 'auto' or 'local')")
        self.ray = ray = connect(config.ray, num_cpus=None)
        self.config = config
        self.seed = int(config.seed)
        self.generator = generator
        self.num_workers = int(config.workers)
        self.shares = split_envs(config.num_envs, self.num_workers)
        self.per_worker = math.ceil(min_transitions / self.num_workers)
        self.max_restarts = max_restarts
        self._actor_cls = ray.remote(num_cpus=1, max_restarts=max_restarts, max_task_retries=0)(RolloutWorker)
        self._config_dict = config.to_dict()
        self.generator_states: list[torch.Tensor] = [
            torch.Generator().manual_seed(worker_generator_seed(self.seed, k)).get_state()
            for k in range(self.num_workers)]
        self.incarnations = [0] * self.num_workers
        self._check_cpus(config.ray)
        self.workers: list[Any] = []
        self.pids: list[int] = []
        self._ensure_workers()
        self.timers = RayTimers()
        self._tasks: tuple[list[str], list[float]] = ([], [])
        self._key = 0
        self._started = False
        #: set to a list to record (worker, incarnation, round key, env copy, start step) per delivered episode
        self.ledger: list[tuple[int, int, int, int, int]] | None = None
        self._zero_counters()

    # --- actors ----------------------------------------------------------------
    def _check_cpus(self, address: str) -> None:
        cpus = int(self.ray.cluster_resources().get("CPU", 0))
        if cpus >= self.num_workers:
            return
        message = (f"--workers {self.num_workers} needs {self.num_workers} CPUs (one per actor), "
                   f"the Ray instance at {address!r} has {cpus}")
        if address == "local":
            raise ValueError(message)
        print(f"warning: {message}; actors wait until the cluster grows", flush=True)

    def _new_actor(self, k: int) -> Any:
        return self._actor_cls.remote(self._config_dict, k, self.shares[k], self.per_worker)

    def _zero_counters(self) -> None:
        self.counters = {"workers": self.num_workers, "worker_restarts": 0, "failed_calls": 0,
                         "episodes_dropped_at_least": 0, "episodes_delivered": 0, "duplicate_episodes": 0}
        self._round_ids: set[tuple[int, int, int, int]] = set()

    def _start_worker(self, k: int) -> Any:
        """Ref of worker ``k``'s round start (task weights, env streams of its incarnation)."""
        tasks, weights = self._tasks
        seed = worker_seed(self.seed, k, self.incarnations[k])
        return self.workers[k].start_round.remote(tasks, weights, seed, self._key, self.incarnations[k])

    def _replace(self, k: int) -> None:
        """Worker ``k`` died: wait for Ray's restart (or make a new actor), restart it on fresh streams."""
        ray = self.ray
        self.incarnations[k] += 1
        self.counters["worker_restarts"] += 1
        deadline = time.monotonic() + RESTART_TIMEOUT_S
        while True:
            try:
                self.pids[k] = ray.get(self._start_worker(k), timeout=RESTART_TIMEOUT_S)
                return
            except ray.exceptions.ActorDiedError:
                # Ray's restart budget is spent (or the actor is gone for good): a new actor
                self._kill_actor(self.workers[k])
                self.workers[k] = self._new_actor(k)
            except (ray.exceptions.ActorUnavailableError, ray.exceptions.RayActorError,
                    ray.exceptions.GetTimeoutError):
                if time.monotonic() > deadline:
                    self._kill_actor(self.workers[k])
                    self.workers[k] = self._new_actor(k)
                    deadline = time.monotonic() + RESTART_TIMEOUT_S
                time.sleep(0.2)

    def kill_worker(self, k: int) -> int:
        """SIGKILL worker ``k``'s process (for fault tests and demos); returns the pid killed."""
        import signal

        pid = self.pids[k]
        os.kill(pid, signal.SIGKILL)
        return pid

    def _kill_actor(self, actor: Any) -> None:
        try:
            self.ray.kill(actor, no_restart=True)
        except Exception:  # already gone
            pass

    def _ensure_workers(self) -> None:
        """(Re)create the actors if :meth:`close` stopped them."""
        if self.workers:
            return
        self.workers = [self._new_actor(k) for k in range(self.num_workers)]
        self.pids = self.ray.get([w.pid.remote() for w in self.workers], timeout=START_TIMEOUT_S)

    def close(self) -> None:
        """Stop the actors (their CPUs go back to Ray); the next :meth:`restart` starts new ones."""
        for w in self.workers:
            self._kill_actor(w)
        self.workers = []

    # --- the Sampler interface ---------------------------------------------------
    def set_task_weights(self, tasks: list[str], weights: list[float]) -> None:
        self._tasks = (list(tasks), [float(w) for w in weights])

    def restart(self, seed: int, key: int = 0) -> None:
        if int(seed) != self.seed:
            raise ValueError(f"RaySampler was built for seed {self.seed}, restart asked for {seed}")
        self._key = int(key)
        self._zero_counters()
        self._ensure_workers()
        ray = self.ray
        refs = [self._start_worker(k) for k in range(self.num_workers)]
        for k, ref in enumerate(refs):
            try:
                self.pids[k] = ray.get(ref, timeout=START_TIMEOUT_S)
            except ray.exceptions.RayError:
                self._replace(k)
        self._started = True

    def sample(self, agent: Agent, min_transitions: int) -> Batch:
        if not self._started:
            raise RuntimeError("call restart(seed) before sample()")
        ray, clock = self.ray, time.perf_counter
        per_worker = math.ceil(min_transitions / self.num_workers)
        c0 = time.process_time()
        t0 = clock()
        self.generator_states[0] = self.generator.get_state()
        # numpy arrays travel through the object store without pickling copies (torch tensors would not)
        weights = ray.put({k: v.detach().numpy() for k, v in agent.state_dict().items()})
        pending = {self.workers[k].sample.remote(weights, self.generator_states[k], per_worker): k
                   for k in range(self.num_workers)}
        results: dict[int, tuple[Batch, torch.Tensor, np.ndarray, dict[str, float]]] = {}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                k = pending.pop(ref)
                try:
                    results[k] = ray.get(ref)
                except ray.exceptions.RayError:
                    # the worker died in the call: its running and just-finished episodes are lost
                    self.counters["failed_calls"] += 1
                    self.counters["episodes_dropped_at_least"] += self.shares[k]
                    self._replace(k)
                    pending[self.workers[k].sample.remote(weights, self.generator_states[k], per_worker)] = k
        t1 = clock()
        parts = []
        slowest = 0.0
        for k in range(self.num_workers):
            batch, state, ids, seconds = results[k]
            self.generator_states[k] = state
            parts.append(batch)
            self.timers.env += seconds["sample_env"]
            self.timers.forward += seconds["sample_forward"]
            self.timers.batch += seconds["sample_batch"]
            slowest = max(slowest, seconds["total"])
            self.timers.worker_cpu += seconds["cpu"]
            self._count_episodes(k, ids)
            if self.ledger is not None:
                self.ledger.extend((k, self.incarnations[k], self._key, int(e), int(s)) for e, s in ids)
        self.generator.set_state(self.generator_states[0])
        batch = concat_batches(parts)
        t2 = clock()
        self.timers.wait += t1 - t0
        self.timers.overhead += max(0.0, (t1 - t0) - slowest)
        self.timers.concat += t2 - t1
        self.timers.driver_cpu += time.process_time() - c0
        self.timers.calls += 1
        return batch

    def _count_episodes(self, k: int, ids: np.ndarray) -> None:
        """Count the delivered episodes of worker ``k`` and any whose id (worker, incarnation,
        env copy, start step) was already delivered this round (there should be none)."""
        inc = self.incarnations[k]
        keys = [(k, inc, e, s) for e, s in ids.tolist()]
        before = len(self._round_ids)
        self._round_ids.update(keys)
        self.counters["episodes_delivered"] += len(keys)
        self.counters["duplicate_episodes"] += len(keys) - (len(self._round_ids) - before)

    # --- what the trainer saves -------------------------------------------------
    def round_info(self) -> dict[str, Any]:
        """This round's fault counters (for the metrics row's ``sampler`` entry)."""
        return dict(self.counters)

    def state_dict(self) -> dict[str, Any]:
        """The action streams of workers 1.. (worker 0's is the trainer's generator)."""
        return {"workers": self.num_workers, "generators": [s.clone() for s in self.generator_states[1:]],
                "incarnations": list(self.incarnations)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["workers"]) != self.num_workers:
            raise ValueError(f"checkpoint was written by {state['workers']} Ray workers, this run has "
                             f"{self.num_workers} (--workers cannot change on --resume)")
        for k, s in enumerate(state["generators"], start=1):
            self.generator_states[k] = s.clone()
        self.incarnations = [int(i) for i in state.get("incarnations", self.incarnations)]
