"""The training loop: sampler -> learner, rounds of the curriculum, the run folder.

One round = ``updates_per_round`` updates under fixed task weights. At each
round boundary the trainer writes a metrics row, TensorBoard scalars and an
atomic checkpoint, updates the curriculum, and restarts every environment from
streams seeded by ``(seed, round)``. Because episodes never cross a round
boundary, a checkpoint needs no environment state, and ``--resume`` continues
exactly as the uninterrupted run would (same metrics, same weights).

A round's steps are :meth:`Trainer._start_round` (weights, env restart),
:meth:`Trainer._update_once` (sample + update) with :meth:`Trainer._show_progress`,
:meth:`Trainer._round_row` (the metrics row) and :meth:`Trainer._end_round`
(curriculum, metrics and TensorBoard, checkpoint). The trainer has no
discrete/continuous branches: the agent registry picks the class for the
world's action kind, and the sampler and learner read the agent's
:class:`~sketchrl.agents.policy.PolicyOutput`.

Restart on collapse (``--restart-below tau``, off by default): after the first
round of an attempt, if the mean reward over the round's drawn tasks is below
tau (and fewer than ``--max-restarts`` restarts happened), the agent gets fresh
initial weights from the stream ``(seed, 2, restart)``, a fresh optimiser and a
fresh curriculum; the episodes already spent stay counted, the round's metrics
row says ``"restart": n``, and the checkpoint keeps the count (docs/robust.md).

``--overlap`` (default: on where ``--off-policy-correction`` resolves to
truncated-is, :meth:`TrainConfig.resolve`; false: the paper's synchronous update) samples batch
i+1 in a second thread while the learner computes the gradient of batch i;
the learner waits for that sample before its optimiser step, so the sampler
reads fixed weights: batch i+1 comes from the weights *before* update i (one
update stale; synchronous: after it), and the run is still deterministic for a
seed. Sampling and the forward/backward then share the two cores; the
optimiser step and the first batch of each round stay serial (episodes never
cross a round boundary). The round's phase timers then overlap (their sum
exceeds the round's wall time); ``timing.overlap_wait`` is the time the
learner waited for the sampler.

The run folder's format is documented in :mod:`sketchrl.training.runs`.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import time
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sketchrl.agents.base import Agent, SpecInfo
from sketchrl.agents.registry import agent_class
from sketchrl.env import make_sketch_env
from sketchrl.rng import stream_seed
from sketchrl.sketch import SketchVecEnv
from sketchrl.threads import pin_threads
from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from sketchrl.training.curriculum import Curriculum, resolve_signal
from sketchrl.training.learner import LOSS_KEYS, NonFiniteError
from sketchrl.training.machine import record_start
from sketchrl.training.metrics import MetricsLogger
from sketchrl.training.offpolicy import make_learner
from sketchrl.training.runs import CheckpointError, load_checkpoint, save_checkpoint
from sketchrl.training.sampler import Batch, LockstepSampler, Sampler
from sketchrl.worlds.registry import world_entry

#: ``--progress lines``: a line inside a round when this many seconds passed without one
LINE_INTERVAL = 30.0

#: keys of a run's config that may change on --resume (they do not change results)
RESUMABLE_OVERRIDES = ("episodes", "progress", "tensorboard", "threads", "ray")


def build_env(config: TrainConfig, num_envs: int, agent_cls: type[Agent] | None = None,
              tasks: list[str] | None = None) -> SketchVecEnv:
    """The sketch env an agent class asks for (collapsed sketches, its subtask cap).

    ``--forced-stop authors`` makes the cap-th step of a subtask the forced STOP
    (the authors' code counts the STOP step itself): the env is built with one
    action fewer per subtask, so a cap of 15 gives 14 actions and a STOP, and
    the independent agent's cap of 100 forces its final STOP on step 100, inside
    the episode cap, where it pays the goal reward.
    """
    cls = agent_cls or agent_class_for(config)
    sub = config.max_subtask_steps if cls.max_subtask_steps is None else cls.max_subtask_steps
    env = make_sketch_env(config.world, num_envs, tasks, world_file=config.world_file,
                          max_steps=config.max_steps, max_subtask_steps=sub,
                          collapse_sketches=cls.collapse_sketches)
    if config.forced_stop == "authors":
        if env.max_subtask_steps < 2:
            raise ValueError(f"config: --forced-stop authors needs a subtask cap >= 2, got {env.max_subtask_steps}")
        env.max_subtask_steps -= 1
    return env


def make_sampler(config: TrainConfig, env: SketchVecEnv, generator: torch.Generator, sparse: bool) -> Sampler:
    """The ``--sampler`` the config names, over ``env``, or Ray rollout workers when ``config.ray`` is set."""
    if config.ray is not None:
        from sketchrl.training.ray_sampler import RaySampler
        return RaySampler(config, generator, config.batch_transitions)
    if config.sampler == "episodes":
        from sketchrl.training.episode_sampler import EpisodeSampler
        return EpisodeSampler(env, generator, config.gamma, config.batch_transitions, sparse=sparse)
    return LockstepSampler(env, generator, config.gamma, config.batch_transitions, sparse=sparse,
                           forward=config.sampler_forward,
                           record_behaviour=config.off_policy_correction != "none")


def world_action_kind(world: str) -> str:
    """``continuous`` or ``discrete``: the kind of actions the named world takes (its registry entry)."""
    return world_entry(world).action_kind


def agent_class_for(config: TrainConfig) -> type[Agent]:
    """The config's agent class for its world's action kind (ValueError if the agent has none)."""
    return agent_class(config.agent, world_action_kind(config.world), world=config.world)


def build_agent_for(config: TrainConfig, env: SketchVecEnv) -> Agent:
    return agent_class_for(config)(SpecInfo.from_env(env), config.agent_config())


def build_curriculum(config: TrainConfig, env: SketchVecEnv, train_idx: Sequence[int]) -> Curriculum:
    """The run's curriculum over ``env``'s tasks ``train_idx``, as the trainer builds it (and replays of runs)."""
    # the lengths the sketch layer executes (1 for every task when the agent collapses sketches)
    return Curriculum(config.curriculum, env.sketch_lengths.tolist(), train_idx,
                      config.l_max_start, config.r_good, config.weight_floor,
                      advance_patience=config.advance_patience, advance_floor=config.advance_floor,
                      advance_plateau=config.advance_plateau, plateau_delta=config.plateau_delta,
                      signal=resolve_signal(config.curriculum_signal, env.spec),
                      uniform_on_advance=config.advance_weights == "uniform")


def training_tasks(config: TrainConfig, task_names: list[str]) -> list[str]:
    """The tasks a run trains on: ``--tasks`` (default all) less ``--hold-out``, in world order.

    Raises ValueError naming the task when a held-out name is not a task of the
    world, and when nothing is left to train on.
    """
    chosen = list(config.tasks) if config.tasks is not None else list(task_names)
    held = list(config.hold_out or [])
    for name in held:
        if name not in task_names:
            raise ValueError(f"--hold-out: unknown task {name!r}; the world's tasks are: {', '.join(task_names)}")
    left = [name for name in chosen if name not in held]
    if not left:
        raise ValueError(f"--hold-out {' '.join(map(repr, held))} leaves no task to train on")
    return left


def default_run_dir(config: TrainConfig, root: Path | str = "runs") -> Path:
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"{config.world}__{config.agent}__{config.seed}__{stamp}"


class Trainer:
    """Trains one agent in one run folder; :meth:`train` runs to the episode budget."""

    def __init__(self, config: TrainConfig, run_dir: Path | str, resume: bool = False):
        cls = agent_class_for(config.validate())
        self.config = config = config.resolve(cls)  # config.json records what auto decided
        self.run_dir = Path(run_dir)
        pin_threads(config.threads)
        self.env = build_env(config, config.num_envs, cls)
        spec = self.env.spec
        train_tasks = config.tasks if not config.hold_out else training_tasks(config, list(spec.task_names))
        self.task_names = spec.task_names
        self.train_idx = spec.task_indices(train_tasks)
        self.agent = build_agent_for(config, self.env)
        self.learner = make_learner(self.agent, config)
        self.curriculum = self._new_curriculum()
        self.generator = torch.Generator().manual_seed(stream_seed(config.seed, 1))
        self.sampler = make_sampler(config, self.env, self.generator, sparse=config.sparse and cls.accepts_sparse)
        self.round = 0
        self.updates = 0
        self.episodes = 0
        self.transitions = 0
        self.wall_seconds = 0.0
        #: restarts on collapse so far, and rounds since the (re)start
        self.restarts = 0
        self.attempt_rounds = 0
        #: one line about metrics.jsonl lines dropped on resume (None: nothing dropped)
        self.resume_note: str | None = None
        #: one line when a resume runs on another CPU or library build than the run's last start
        self.machine_note: str | None = None
        if resume:
            runs.check_world_unchanged(self.run_dir, spec.path)
            path = self.run_dir / runs.CHECKPOINT
            try:
                self._restore(load_checkpoint(path))
            except (KeyError, RuntimeError, ValueError) as e:
                if isinstance(e, CheckpointError):
                    raise
                raise CheckpointError(
                    f"{path}: does not match this sketchrl version and config "
                    f"({type(e).__name__}: {e}); start a new run") from None
            # the rows the checkpoint covers must be intact before any training (runs.check_metrics_for_resume)
            self.resume_note = runs.check_metrics_for_resume(
                self.run_dir, self.round, {"updates": self.updates, "episodes": self.episodes})
            self.machine_note = record_start(self.run_dir, self.episodes)
        else:
            if config.init_from:
                self._init_from(Path(config.init_from))
            self._create_run_dir()
        self.logger = MetricsLogger(self.run_dir, tensorboard=config.tensorboard, keep_rows=self.round)
        self._pool: ThreadPoolExecutor | None = None
        self._pending: Future | None = None
        self._wait = 0.0

    def _init_from(self, source: Path) -> None:
        """Load the agent's weights from ``source``'s checkpoint (``--init-from``); nothing else of it."""
        state = load_checkpoint(source / runs.CHECKPOINT)
        theirs = json.loads(state["config"]) if isinstance(state.get("config"), str) else {}
        for key in ("world", "agent"):
            if key in theirs and theirs[key] != getattr(self.config, key):
                raise ValueError(f"--init-from {source}: that run trained {key} {theirs[key]!r}, "
                                 f"this one asks for {getattr(self.config, key)!r}")
        try:
            self.agent.load_state_dict(state["agent"])
        except RuntimeError as e:
            first = str(e).strip().splitlines()
            raise ValueError(f"--init-from {source}: its agent does not fit this run's model settings "
                             f"(--hidden, --critic, --obs-norm, ...): {first[1].strip() if len(first) > 1 else e}"
                             ) from None

    def _new_curriculum(self) -> Curriculum:
        return build_curriculum(self.config, self.env, self.train_idx)

    # --- run folder ----------------------------------------------------------
    def _create_run_dir(self) -> None:
        d = self.run_dir
        if d.exists() and any(d.iterdir()):
            raise FileExistsError(f"{d}: the run folder exists and is not empty (use --resume {d} to continue it)")
        d.mkdir(parents=True, exist_ok=True)
        save_config(self.config, d)
        runs.write_world_copy(d, self.env.spec.path)
        record_start(d, 0)

    def state_dict(self) -> dict[str, Any]:
        return {
            "config": json.dumps(self.config.to_dict()),
            "agent": self.agent.state_dict(),
            "optimizer": self.learner.optimizer.state_dict(),
            "curriculum": self.curriculum.state_dict(),
            "generator": self.generator.get_state(),
            "counters": {"round": self.round, "updates": self.updates, "episodes": self.episodes,
                         "transitions": self.transitions, "wall_seconds": self.wall_seconds,
                         "restarts": self.restarts, "attempt_rounds": self.attempt_rounds},
            **({"sampler": self.sampler.state_dict()} if hasattr(self.sampler, "state_dict") else {}),
        }

    def _restore(self, state: dict[str, Any]) -> None:
        self.agent.load_state_dict(state["agent"])
        self.learner.optimizer.load_state_dict(state["optimizer"])
        self.curriculum.load_state_dict(state["curriculum"])
        self.generator.set_state(state["generator"])
        if "sampler" in state and hasattr(self.sampler, "load_state_dict"):
            self.sampler.load_state_dict(state["sampler"])
        c = state["counters"]
        self.round, self.updates, self.episodes = int(c["round"]), int(c["updates"]), int(c["episodes"])
        self.transitions, self.wall_seconds = int(c["transitions"]), float(c["wall_seconds"])
        # checkpoints from before restarts existed: no restart happened, and the run is past its first round
        self.restarts = int(c.get("restarts", 0))  # type: ignore[misc]
        self.attempt_rounds = int(c.get("attempt_rounds", self.round))  # type: ignore[misc]

    @property
    def finished(self) -> bool:
        return self.episodes >= self.config.episodes

    # --- training --------------------------------------------------------------
    def train(self) -> list[dict[str, Any]]:
        """Run rounds until the episode budget is spent; returns this call's metrics rows.

        Progress (``--progress``): ``bar`` a tqdm bar, ``lines`` one plain line per
        round (:func:`progress_line`), ``auto`` the bar on a terminal and lines
        otherwise (logs get no carriage returns), ``off`` nothing. A non-finite
        loss or gradient stops the run with :class:`NonFiniteError` before the
        optimiser step, so the checkpoint of the last finished round stays as it was.
        """
        cfg = self.config
        mode = resolve_progress(cfg.progress)
        bar = None
        if mode == "bar":
            from tqdm import tqdm
            bar = tqdm(total=cfg.episodes, initial=min(self.episodes, cfg.episodes), unit="ep",
                       dynamic_ncols=True, smoothing=0.05)
        self._lines = mode == "lines"
        self._last_line = time.monotonic()
        note = self.curriculum_note()
        if note and mode != "off":
            (bar.write if bar is not None else print)(note)
        rows = []
        try:
            while not self.finished:
                rows.append(self._round(bar))
        except NonFiniteError as e:
            kept = (f"the checkpoint of round {self.round - 1} ({self._checkpoint_episodes} episodes) is kept "
                    f"unchanged in {self.run_dir / runs.CHECKPOINT}" if self.round > 1
                    else "no checkpoint was written")
            raise NonFiniteError(f"training stopped in round {self.round}: {e}; {kept}; "
                                 f"try a smaller --lr or --grad-clip") from None
        finally:
            if bar is not None:
                bar.close()
            self.logger.close()
            if hasattr(self.sampler, "close"):
                self.sampler.close()
            if self._pool is not None:
                self._pool.shutdown(wait=True)
                self._pool = None
        return rows

    @property
    def _checkpoint_episodes(self) -> int:
        rows = runs.read_metrics(self.run_dir, strict=False) if (self.run_dir / runs.METRICS).exists() else []
        return int(rows[-1]["episodes"]) if rows else 0

    def curriculum_note(self) -> str | None:
        """Why the curriculum's first l_max is above ``--l-max-start`` (no trained task that short), else None."""
        start, l_max = self.config.l_max_start, self.curriculum.l_max
        if self.round == 0 and self.curriculum.by_length and l_max > start:
            lengths = ", ".join(str(k) for k in range(start, l_max))
            return f"curriculum: l_max starts at {l_max} (no trained task has a sketch of length {lengths})"
        return None

    def _round(self, bar: Any) -> dict[str, Any]:
        """One curriculum round: its updates, then the metrics row, curriculum step and checkpoint."""
        stats = self._start_round()
        start = time.perf_counter()
        for _ in range(self.config.updates_per_round):
            self._update_once(stats)
            self._show_progress(bar, stats)
            if getattr(self, "_lines", False) and time.monotonic() - self._last_line >= LINE_INTERVAL:
                self._print_line(self._heartbeat(stats, time.perf_counter() - start))
            if self.finished:
                break
        elapsed = time.perf_counter() - start
        self.wall_seconds += elapsed
        row = self._round_row(stats, elapsed)
        self._end_round(stats, row)
        if bar is not None:
            bar.set_postfix_str(f"round {self.round} l_max {self.curriculum.l_max} reward {row['mean_reward']:.3f}")
        line = progress_line(row, self.config.episodes, self.config.updates_per_round)
        runs.append_log_line(self.run_dir, line)
        if getattr(self, "_lines", False):
            self._print_line(line)
        return row

    def _print_line(self, line: str) -> None:
        print(line, flush=True)
        self._last_line = time.monotonic()

    def _heartbeat(self, stats: RoundStats, elapsed: float) -> str:
        """A line inside a long round (``--progress lines``), so a log shows progress at least every 30 s."""
        reward = float(stats.task_reward(undrawn=0.0).mean())
        rate = stats.episodes / max(elapsed, 1e-9)
        return (f"round {self.round}: update {stats.updates}/{self.config.updates_per_round}, "
                f"{self.episodes:,}/{self.config.episodes:,} episodes, l_max {stats.l_max}, "
                f"mean reward so far {reward:.3f}, {rate:,.0f} episodes/s")

    def _start_round(self) -> RoundStats:
        """Set the round's task weights, restart the envs from the round's streams, zero the timers."""
        idx, weights = self.curriculum.weights()
        self.sampler.set_task_weights([self.task_names[i] for i in idx], weights.tolist())
        self.round += 1
        self.sampler.restart(self.config.seed, key=self.round)
        self.sampler.timers.reset()
        for k in self.learner.timers:
            self.learner.timers[k] = 0.0
        self._wait = 0.0
        return RoundStats(len(self.task_names), self.curriculum.l_max)

    def _update_once(self, stats: RoundStats) -> None:
        """Sample a batch, update on it, and count its episodes."""
        if self.config.lr_decay_end:
            self.learner.set_progress(self.transitions)
        if self.config.overlap:
            batch, losses = self._update_overlapped(stats)
        else:
            batch = self.sampler.sample(self.agent, self.config.batch_transitions)
            losses = self.learner.update(batch)
        stats.add(batch, losses)
        self.updates += 1
        self.episodes += batch.num_episodes
        self.transitions += batch.num_transitions

    def _update_overlapped(self, stats: RoundStats) -> tuple[Batch, dict[str, float]]:
        """``--overlap``: this update's batch (sampled during the last update, or now if it is the
        round's first), and the next batch sampled in the other thread while this one's
        gradient is computed, finished before the optimiser step (module docstring)."""
        cfg = self.config
        if self._pending is not None:
            batch = self._pending.result()
            self._pending = None
        else:
            batch = self.sampler.sample(self.agent, cfg.batch_transitions)
        more = stats.updates + 1 < cfg.updates_per_round and self.episodes + batch.num_episodes < cfg.episodes
        if more:
            if self._pool is None:
                # numba's thread count is per calling thread: the sampler thread gets the run's own
                # (left at the core count, its parallel env kernels fought the learner for the cores)
                self._pool = ThreadPoolExecutor(1, thread_name_prefix="sampler", initializer=pin_threads,
                                                initargs=(cfg.threads,))
            pending = self._pending = self._pool.submit(self.sampler.sample, self.agent, cfg.batch_transitions)

            def wait() -> None:
                t0 = time.perf_counter()
                pending.result()
                self._wait += time.perf_counter() - t0
            self.learner.before_step = wait
        try:
            losses = self.learner.update(batch)
        finally:
            self.learner.before_step = None
        return batch, losses

    def _show_progress(self, bar: Any, stats: RoundStats) -> None:
        if bar is None:
            return
        bar.update(min(self.episodes, self.config.episodes) - bar.n)
        if stats.updates % 20 == 0:
            reward = float(stats.task_reward(undrawn=0.0).mean())
            bar.set_postfix_str(f"round {self.round} l_max {stats.l_max} reward {reward:.3f}")

    def _round_row(self, stats: RoundStats, elapsed: float) -> dict[str, Any]:
        """The round's metrics row (format: :mod:`sketchrl.training.runs`)."""
        task_reward = stats.task_reward()
        timing = {**self.sampler.timers.as_dict(), **self.learner.timers}
        if self.config.overlap:
            timing["overlap_wait"] = self._wait
        timing["round"] = elapsed
        n = max(stats.updates, 1)
        return {
            "round": self.round,
            "updates": self.updates,
            "episodes": self.episodes,
            "transitions": self.transitions,
            "wall_seconds": round(self.wall_seconds, 3),
            "episodes_per_second": round(stats.episodes / max(elapsed, 1e-9), 2),
            "l_max": int(stats.l_max),
            "task_reward": {name: (None if np.isnan(r) else float(r)) for name, r in zip(self.task_names, task_reward, strict=True)},
            "mean_reward": float(np.nan_to_num(task_reward, nan=0.0).mean()),
            "task_completion": {name: (None if np.isnan(c) else float(c))
                                for name, c in zip(self.task_names, stats.task_completion(), strict=True)},
            "losses": {k: stats.loss_sum[k] / n for k in LOSS_KEYS},
            "grad_norm": stats.loss_sum["grad_norm"] / n,
            "timing": {k: round(v, 4) for k, v in timing.items()},
            **({"sampler": self.sampler.round_info()} if hasattr(self.sampler, "round_info") else {}),
        }

    def _end_round(self, stats: RoundStats, row: dict[str, Any]) -> None:
        """Advance the curriculum (or restart on collapse), write the row (metrics, TensorBoard) and the checkpoint."""
        collapsed = self._collapsed(stats)
        self.curriculum.end_round(stats.task_reward(), stats.task_completion())
        self.attempt_rounds += 1
        if collapsed:
            self._restart()
            row["restart"] = self.restarts
        self.logger.write(row)
        save_checkpoint(self.run_dir / runs.CHECKPOINT, self.state_dict())


    def _collapsed(self, stats: RoundStats) -> bool:
        """``--restart-below``: the first round of an attempt left the drawn tasks' mean reward below tau."""
        cfg = self.config
        if cfg.restart_below <= 0 or self.attempt_rounds > 0 or self.restarts >= cfg.max_restarts or self.finished:
            return False
        drawn = np.nan_to_num(stats.task_reward()[self.curriculum.active()], nan=0.0)
        return float(drawn.mean()) < cfg.restart_below

    def _restart(self) -> None:
        """Fresh initial weights from the stream ``(seed, 2, restarts)``, a fresh optimiser and curriculum."""
        cfg = self.config
        self.restarts += 1
        agent_cfg = dataclasses.replace(cfg.agent_config(), seed=stream_seed(cfg.seed, 2, self.restarts))
        fresh = agent_class_for(cfg)(SpecInfo.from_env(self.env), agent_cfg)
        self.agent.load_state_dict(fresh.state_dict())
        self.learner = make_learner(self.agent, cfg)
        self.curriculum = self._new_curriculum()
        self.attempt_rounds = 0


class RoundStats:
    """What one round accumulates: per-task reward sums and counts, loss sums, updates."""

    def __init__(self, num_tasks: int, l_max: int):
        self.num_tasks = num_tasks
        self.l_max = l_max
        self.reward_sum = np.zeros(num_tasks)
        self.reward_n = np.zeros(num_tasks)
        self.completed_sum = np.zeros(num_tasks)
        self.loss_sum = dict.fromkeys((*LOSS_KEYS, "grad_norm"), 0.0)
        self.updates = 0

    def add(self, batch: Batch, losses: dict[str, float]) -> None:
        for k in self.loss_sum:
            self.loss_sum[k] += losses[k]
        self.updates += 1
        t = self.num_tasks
        self.reward_sum += np.bincount(batch.episode_task, weights=batch.episode_reward, minlength=t)
        self.reward_n += np.bincount(batch.episode_task, minlength=t)
        if batch.episode_completed is not None:
            self.completed_sum += np.bincount(batch.episode_task, weights=batch.episode_completed, minlength=t)

    @property
    def episodes(self) -> int:
        return int(self.reward_n.sum())

    def task_completion(self, undrawn: float = np.nan) -> np.ndarray:
        """Share of episodes per task whose final STOP came with the goal met (``undrawn`` where none)."""
        return np.where(self.reward_n > 0, self.completed_sum / np.maximum(self.reward_n, 1), undrawn)

    def task_reward(self, undrawn: float = np.nan) -> np.ndarray:
        """Mean episode reward per task (``undrawn`` where a task drew no episode)."""
        return np.where(self.reward_n > 0, self.reward_sum / np.maximum(self.reward_n, 1), undrawn)


def resolve_progress(mode: str | bool, stream: Any = None) -> str:
    """``bar``, ``lines`` or ``off``: ``auto`` is the bar when ``stream`` (stdout) is a terminal, else lines."""
    from sketchrl.training.config import progress_mode

    mode = progress_mode(mode)
    if mode != "auto":
        return mode
    stream = sys.stdout if stream is None else stream
    return "bar" if getattr(stream, "isatty", lambda: False)() else "lines"


def progress_line(row: dict[str, Any], budget: int, updates_per_round: int | None = None) -> str:
    """One plain line for a finished round (``--progress lines``): counters, reward, speed, time left."""
    done = int(row["episodes"])
    rate = float(row["episodes_per_second"])
    left = max(budget - done, 0)
    eta = _clock(left / rate) if rate > 0 and left else ("0s" if not left else "?")
    pct = 100.0 * min(done, budget) / max(budget, 1)
    return (f"round {row['round']}: {done:,}/{budget:,} episodes ({pct:.0f}%), l_max {row['l_max']}, "
            f"mean reward {row['mean_reward']:.3f}, {rate:,.0f} episodes/s, "
            f"elapsed {_clock(float(row['wall_seconds']))}, left ~{eta}")


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


def save_config(config: TrainConfig, run_dir: Path) -> None:
    runs.write_config(run_dir, config)


def train(config: TrainConfig, out: Path | str | None = None) -> Trainer:
    """Start a new run (in ``out`` or ``runs/<world>__<agent>__<seed>__<time>``) and train it."""
    trainer = Trainer(config, out if out is not None else default_run_dir(config))
    trainer.train()
    return trainer


def load_run_config(run_dir: Path | str, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """A run's saved config, with the allowed ``--resume`` overrides applied."""
    config = runs.read_config(run_dir)
    for key, value in (overrides or {}).items():
        if key not in RESUMABLE_OVERRIDES:
            raise ValueError(f"--{key.replace('_', '-')} cannot change on --resume "
                             f"(only {', '.join('--' + k for k in RESUMABLE_OVERRIDES)} can)")
        setattr(config, key, value)
    return config.validate()


def resume(run_dir: Path | str, overrides: dict[str, Any] | None = None) -> Trainer:
    """Continue a run from its last checkpoint (exactly as if it had not stopped)."""
    config = load_run_config(run_dir, overrides)
    trainer = Trainer(config, run_dir, resume=True)
    if overrides and "episodes" in overrides:
        save_config(config, Path(run_dir))
    trainer.train()
    return trainer


#: keys a fork may change beside --resume's and the world file: the step-size schedule, a change of
#: training at a chosen point as the world file's is (a schedule is a function of the env steps, so
#: one set at the fork starts from the source's counter)
FORK_OVERRIDES = ("lr_decay_start", "lr_decay_end", "lr_final")

#: what a fork copies from its source run (those present); rows of metrics beyond the checkpoint are dropped on start
FORK_COPIES = (runs.CHECKPOINT, runs.METRICS, runs.LOG, runs.MACHINE)


def fork(source: Path | str, out: Path | str, world_file: str, overrides: dict[str, Any] | None = None) -> Trainer:
    """A new run folder ``out`` that continues ``source`` from its last checkpoint under ``world_file``.

    Everything of the source carries over: weights, optimiser, curriculum,
    random streams, counters, and the metrics rows the checkpoint covers, so
    the fork's first rows are the source's and only the world changes from the
    next round on. This is the way to change a reward or a cap at a chosen
    point of training (for the cliff, ``failed_stop_reward`` once the ant
    walks), which ``--resume`` refuses by design (:func:`runs.check_world_unchanged`)
    and ``--init-from`` does only with a fresh optimiser and curriculum.
    ``overrides``: the fields ``--resume`` may change and :data:`FORK_OVERRIDES`
    (the step-size schedule). The world file must be of the same world, with
    the run's tasks and feature layout.
    """
    source, out = Path(source), Path(out)
    overrides = dict(overrides or {})
    schedule = {k: overrides.pop(k) for k in FORK_OVERRIDES if k in overrides}
    config = load_run_config(source, overrides)
    if config.trains_options:
        raise ValueError(f"--fork {source}: the options trainer (--oc-variant authors) cannot be forked")
    if not (source / runs.CHECKPOINT).is_file():
        raise CheckpointError(f"--fork {source}: no checkpoint (the run has not finished a round yet?)")
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out}: the run folder exists and is not empty")
    before = config.world_file
    config = dataclasses.replace(config, world_file=world_file, **schedule).validate()
    out.mkdir(parents=True, exist_ok=True)
    try:
        for name in FORK_COPIES:
            if (source / name).is_file():
                shutil.copyfile(source / name, out / name)
        save_config(config, out)
        try:
            trainer = Trainer(config, out, resume=True)
        except CheckpointError as e:
            raise ValueError(f"--fork {source} --world-file {world_file}: the source's checkpoint does not fit "
                             f"this world file (its tasks or features differ?): {e}") from None
    except BaseException:
        shutil.rmtree(out)  # no half fork: the folder was empty before
        raise
    runs.write_world_copy(out, trainer.env.spec.path)
    runs.write_fork(out, {"source": str(source), "round": trainer.round, "episodes": trainer.episodes,
                          "world_file_before": before, "world_file": world_file, **schedule})
    return trainer


def summary(trainer: Trainer) -> str:
    """The last full round's per-task training rewards, as a small table (a short last round is named, not used)."""
    rows = runs.read_metrics(trainer.run_dir)
    if not rows:
        return "no rounds finished"
    last = rows[-1]
    k = runs.last_full_round(rows, trainer.config.updates_per_round)
    shown = rows[k]
    which = f"round {shown['round']}, the last full round" if k == len(rows) - 1 or len(rows) == 1 else (
        f"round {shown['round']}, the last full round; round {last['round']} ran only "
        f"{last['updates'] - shown['updates']} updates")
    width = max(len("mean over all tasks"), *(len(t) for t in shown["task_reward"]))
    lines = [f"after {last['episodes']} episodes, {last['updates']} updates, {last['wall_seconds']:.0f} s "
             f"({last['episodes'] / max(last['wall_seconds'], 1e-9):.0f} episodes/s); l_max {last['l_max']}",
             f"training reward of {which}:",
             f"{'task':<{width}}  reward"]
    for name, r in shown["task_reward"].items():
        lines.append(f"{name:<{width}}  {'-' if r is None else f'{r:.3f}'}")
    lines.append(f"{'mean over all tasks':<{width}}  {shown['mean_reward']:.3f}")
    lines.append("('-': the curriculum drew no episode of the task that round; it counts 0 in the mean)")
    return "\n".join(lines)
