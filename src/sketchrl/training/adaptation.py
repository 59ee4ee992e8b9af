"""Adaptation (docs/paper.md sections 7-8, Table 1): learn new tasks without a sketch by sequencing learned skills.

``sketchrl adapt RUN --tasks ...`` gives the tasks (usually the run's
``--hold-out`` ones) no sketch. What happens depends on the trained agent:

* **modular** (and any agent registered in :data:`SKILL_SETS`): a high-level
  controller (:mod:`sketchrl.agents.controller`, Q-learning over the skills as
  the authors ran it) chooses which skill runs next or ends the episode; the
  chosen skill acts until its STOP (or the subtask cap forces one). The
  skills keep training with the run's actor-critic on the episodes' returns
  (``--train-skills false`` freezes them). :class:`AdaptationTrainer`.
* **option-critic**: adapts with its options, as the paper's baseline: the
  trainer learns the new tasks with the agent's own algorithm, starting from
  the run's weights (``--init-from``: the options, their terminations and
  the trained tasks' Q over options); each new task's Q over options starts
  untrained, since no episode of it was ever drawn (:func:`retrain_config`).
  The options keep training, like the modular agent's skills.
* **independent**: there is nothing to reuse; the new tasks are learnt from
  scratch by the trainer (:func:`retrain_config`), the paper's 0.01.
* **joint**: no adaptation in the paper (Table 1's "-"); refused.

Another agent whose learned skills end themselves with STOP adapts through
the controller by adding one line to :data:`SKILL_SETS` -- a function
returning its :class:`SkillSet` (each skill's name and the
``ObsBatch.symbol`` row the agent reads for it). Nothing else changes.

The adaptation folder (default ``RUN/adapt``) holds ``adapt.json`` (the
:class:`AdaptConfig`), ``metrics.jsonl`` (:class:`~sketchrl.training.runs.MetricsRow`
rows; ``task_reward`` covers the adapted tasks, ``mean_reward`` is their mean,
``losses`` add ``q``, and the row adds ``epsilon``), ``tb/`` and
``checkpoint.pt`` (skills, their optimiser, the controller, its target and
optimiser, the replay, the random streams). As in the trainer, environments
restart at every round from streams seeded by ``(seed, round)``, so a resumed
adaptation continues exactly as the uninterrupted one.

A decision step (at an episode's start or after a skill's STOP) comes before
the world step: a copy that ends its episode by "terminate" is paid the goal
reward (if the task's goal holds) on its last skill step, as the sketch layer
pays it on the final STOP.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sketchrl.agents.base import Agent, SpecInfo
from sketchrl.agents.config import default_options
from sketchrl.agents.controller import (
    TERMINATE,
    DecisionReplay,
    LinearQ,
    PerTaskReplay,
    QSettings,
    choose,
    epsilon,
    q_step,
    q_step_per_task,
    sync_target,
)
from sketchrl.rng import stream_seed
from sketchrl.threads import pin_threads
from sketchrl.training import runs
from sketchrl.training.config import TrainConfig
from sketchrl.training.curriculum import Curriculum
from sketchrl.training.evaluate import LoadedRun, load_run
from sketchrl.training.learner import LOSS_KEYS, Learner
from sketchrl.training.machine import record_start
from sketchrl.training.metrics import MetricsLogger
from sketchrl.training.observations import ObsBuffer
from sketchrl.training.returns import gather_episodes
from sketchrl.training.sampler import Batch, env_seeds
from sketchrl.training.trainer import (
    agent_class_for,
    build_env,
    progress_line,
    resolve_progress,
    save_config,
    training_tasks,
)

ADAPT_DIR = "adapt"
ADAPT_CONFIG = "adapt.json"


# --- the skills an agent offers ------------------------------------------------
@dataclass(frozen=True)
class SkillSet:
    """Learned skills that end themselves with STOP: their names and the ``ObsBatch.symbol`` row of each."""

    names: tuple[str, ...]
    symbols: np.ndarray

    def __len__(self) -> int:
        return len(self.names)


def symbol_skills(agent: Agent, info: SpecInfo) -> SkillSet:
    """Every subpolicy of the modular agent is a skill: one per symbol it was built with (the world's sketch
    symbols, or the options of :func:`fresh_options`)."""
    own = getattr(agent, "info", info)
    return SkillSet(tuple(own.symbol_names), np.arange(own.num_symbols, dtype=np.int64))


#: agent name -> its skills, sequenced by the Q-learning controller
SKILL_SETS: dict[str, Callable[[Agent, SpecInfo], SkillSet]] = {"modular": symbol_skills}
#: agents that adapt by training on the new tasks with the trainer -> whether they start from the run's weights
RETRAINED: dict[str, bool] = {"independent": False, "option-critic": True}


# --- configuration -----------------------------------------------------------------
@dataclass
class AdaptConfig:
    """Everything an adaptation depends on (written to ``adapt.json``)."""

    source: str
    tasks: list[str]
    episodes: int = 300_000
    seed: int = 0
    num_envs: int = 100
    #: skill transitions per actor-critic update (and per controller iteration)
    batch_transitions: int = 2000
    iterations_per_round: int = 50
    train_skills: bool = True
    #: draw the tasks with weights 1 - last round's reward + ``weight_floor`` (the authors' curriculum
    #: weighting; option-critic as they ran it), instead of uniformly
    task_weighting: bool = False
    weight_floor: float = 0.01
    #: write the checkpoint after a round once this many seconds passed since the last one (and after the
    #: last round): it holds the controller's replay, ~250 MB on craft, too much to rewrite every 3 s round
    checkpoint_seconds: float = 60.0
    controller: dict[str, Any] = field(default_factory=lambda: dataclasses.asdict(QSettings()))
    threads: int = 1
    tensorboard: bool = True
    progress: bool = True

    def q_settings(self) -> QSettings:
        unknown = sorted(set(self.controller) - {f.name for f in dataclasses.fields(QSettings)})
        if unknown:
            raise ValueError(f"{ADAPT_CONFIG}: unknown controller setting(s) {', '.join(map(repr, unknown))}")
        return QSettings(**self.controller).validate()

    def validate(self) -> AdaptConfig:
        for name in ("episodes", "num_envs", "batch_transitions", "iterations_per_round", "threads"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"adapt: --{name.replace('_', '-')} must be an integer >= 1, got {value!r}")
        if not self.tasks:
            raise ValueError("adapt: --tasks must name at least one task")
        if not (isinstance(self.checkpoint_seconds, (int, float)) and self.checkpoint_seconds >= 0):
            raise ValueError(f"adapt: checkpoint_seconds must be a number >= 0, got {self.checkpoint_seconds!r}")
        if not isinstance(self.task_weighting, bool):
            raise ValueError(f"adapt: task_weighting must be true or false, got {self.task_weighting!r}")
        if not (isinstance(self.weight_floor, (int, float)) and self.weight_floor >= 0):
            raise ValueError(f"adapt: weight_floor must be a number >= 0, got {self.weight_floor!r}")
        self.q_settings()
        return self

    @classmethod
    def load(cls, path: Path) -> AdaptConfig:
        data = runs.read_json_file(path)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{path}: unknown key(s) {', '.join(map(repr, unknown))}")
        return cls(**data).validate()


def retrain_config(source: TrainConfig, source_dir: Path | str, tasks: list[str], episodes: int,
                   seed: int | None = None) -> TrainConfig:
    """The training config that learns ``tasks`` with the source run's agent and settings: from the weights in
    ``source_dir`` for the agents :data:`RETRAINED` marks (option-critic's options), from scratch for the others."""
    if source.agent not in RETRAINED:
        raise ValueError(f"adapt: the {source.agent!r} agent is not retrained to adapt "
                         f"(retrained: {', '.join(RETRAINED)})")
    init_from = str(source_dir) if RETRAINED[source.agent] else None
    cfg = dataclasses.replace(source, tasks=list(tasks), hold_out=None, episodes=int(episodes), init_from=init_from)
    if seed is not None:
        cfg.seed = int(seed)
    return cfg.validate()


# --- option-critic as the authors ran it ---------------------------------------------
def fresh_options(config: TrainConfig, run_dir: Path | str) -> LoadedRun:
    """Untrained skills for ``--agent option-critic --oc-variant authors``: a modular agent with K subpolicies.

    The authors' option-critic baseline (their ``ModularACInteractiveModel``,
    the 'Opt-Crit' curve of Figure 4) is the adaptation machinery run from
    scratch: K actor-critic subpolicies that end themselves with a learned STOP,
    named ``option 0 .. K-1`` and tied to no sketch symbol, sequenced per task
    by the Q-learning controller. The agent is the modular one built for K
    symbols; its settings (hidden units, STOP bias, critic, learning rate) are
    the run's.
    """
    modular = dataclasses.replace(config, agent="modular", oc_variant="bacon-precup")
    k = config.options or default_options(config.world)
    info = SpecInfo.from_env(build_env(modular, 1))
    info = dataclasses.replace(info, num_symbols=k, symbol_names=tuple(f"option {i}" for i in range(k)))
    agent = agent_class_for(modular)(info, modular.agent_config())
    return LoadedRun(Path(run_dir), modular, agent, {"optimizer": Learner(agent, modular).optimizer.state_dict()})


def options_adapt_config(config: TrainConfig, run_dir: Path | str, task_names: list[str]) -> AdaptConfig:
    """The adaptation settings of an authors'-variant option-critic run: every training task, no sketch,
    the run's budget, seed and threads; tasks weighted by reward unless ``--curriculum none``/``length``."""
    controller = {**dataclasses.asdict(QSettings()), "init": config.controller_init,
                  "replay_scope": config.controller_replay}
    return AdaptConfig(source=str(run_dir), tasks=training_tasks(config, task_names), episodes=config.episodes,
                       seed=config.seed, threads=config.threads, tensorboard=config.tensorboard,
                       controller=controller,
                       progress=resolve_progress(config.progress) == "bar",
                       task_weighting=config.curriculum in ("weight", "length+weight"),
                       weight_floor=config.weight_floor).validate()


def load_source(run_dir: Path | str) -> LoadedRun:
    """The trained agent an adaptation sequences: a run's agent, or an authors'-variant option-critic run's
    options (its skills, their optimiser; its controller is not carried over, the new tasks get their own)."""
    config = runs.read_config(run_dir)
    if not config.trains_options:
        return load_run(run_dir)
    state = runs.load_checkpoint(Path(run_dir) / runs.CHECKPOINT)
    loaded = fresh_options(config, run_dir)
    loaded.agent.load_state_dict(state["agent"])
    loaded.agent.eval()
    return LoadedRun(loaded.run_dir, loaded.config, loaded.agent, state)


def retrains(source: TrainConfig) -> bool:
    """Whether ``sketchrl adapt`` learns the new tasks by retraining the source run's agent (:data:`RETRAINED`)
    rather than by sequencing its skills with the controller (an authors'-variant option-critic has skills)."""
    return source.agent in RETRAINED and not source.trains_options


def options_trainer(config: TrainConfig, run_dir: Path | str, resume: bool = False,
                    save: bool = True) -> AdaptationTrainer:
    """The trainer of an authors'-variant option-critic run in ``run_dir`` (config.json beside adapt.json;
    ``save``: write config.json and the machine.json entry, as a new or resumed run does; not when the
    folder is opened only to evaluate it)."""
    run_dir = Path(run_dir)
    config = config.resolve(agent_class_for(config))
    fresh = fresh_options(config, run_dir)
    if resume:
        adapt = AdaptConfig.load(run_dir / ADAPT_CONFIG)
        adapt = dataclasses.replace(adapt, episodes=config.episodes, threads=config.threads,
                                    progress=resolve_progress(config.progress) == "bar").validate()
        trainer = AdaptationTrainer(adapt, run_dir, resume=True, loaded=fresh, record_machine=save)
    else:
        trainer = AdaptationTrainer(options_adapt_config(config, run_dir, list(fresh.agent.info.task_names)),
                                    run_dir, loaded=fresh)
    if save:
        save_config(config, run_dir)
    trainer.print_lines = resolve_progress(config.progress) == "lines"
    return trainer


# --- the adaptation trainer -------------------------------------------------------
class AdaptationTrainer:
    """A Q-learning controller over a trained run's skills, learning tasks without a sketch."""

    def __init__(self, config: AdaptConfig, out: Path | str, resume: bool = False,
                 loaded: LoadedRun | None = None, record_machine: bool = True):
        self.config = config.validate()
        self.settings = config.q_settings()
        self.out = Path(out)
        pin_threads(config.threads)
        self.loaded = loaded if loaded is not None else load_source(config.source)
        agent = self.agent = self.loaded.agent
        if agent.name not in SKILL_SETS:
            raise ValueError(f"adapt: the {agent.name!r} agent has no skills to sequence "
                             f"(agents with skills: {', '.join(SKILL_SETS)}; retrained: {', '.join(RETRAINED)})")
        env = self.env = self.loaded.make_env(config.num_envs)
        self.world = env.world
        self.tasks = list(config.tasks)
        env.set_task_weights(self.tasks)  # UnknownTaskError naming the world's tasks
        self.task_idx = env.spec.task_indices(self.tasks)
        self.curriculum = Curriculum("weight" if config.task_weighting else "none", env.sketch_lengths.tolist(),
                                     self.task_idx, weight_floor=config.weight_floor)
        self.info = SpecInfo.from_env(env)
        self.skills = SKILL_SETS[agent.name](agent, self.info)
        self.num_choices = len(self.skills) + 1
        # the skills learn from episodes their current weights sampled: nothing to correct
        run_cfg = dataclasses.replace(self.loaded.config, threads=config.threads, off_policy_correction="none")
        agent.train()
        self.learner = Learner(agent, run_cfg)
        self.learner.optimizer.load_state_dict(self.loaded.state["optimizer"])
        self.gamma = float(run_cfg.gamma)
        f = self.feature_size = int(self.world.feature_size)
        self.q = LinearQ(env.num_tasks, f, self.num_choices, init=self.settings.init,
                         seed=stream_seed(config.seed, 13))
        self.target_q = LinearQ(env.num_tasks, f, self.num_choices)
        sync_target(self.q, self.target_q)
        self.q_optimizer = torch.optim.RMSprop(self.q.parameters(), lr=self.settings.lr, alpha=0.9, eps=1e-5)
        self.per_task = self.settings.replay_scope == "per-task"
        self.replay: DecisionReplay | PerTaskReplay = (PerTaskReplay(env.num_tasks, f, self.settings) if self.per_task
                                                       else DecisionReplay(f, self.settings))
        #: per-task: the authors' rollouts so far (one Q step of every ready task each) and the episodes since
        #: the last; epsilon and the target sync count these ticks, as their learners count their iterations
        self.q_ticks = self.episodes_to_tick = 0
        self.generator = torch.Generator().manual_seed(stream_seed(config.seed, 11))
        self.rng = np.random.default_rng(stream_seed(config.seed, 12))
        self.round = self.updates = self.episodes = self.transitions = self.q_steps = 0
        self.wall_seconds = 0.0
        #: evaluation mode: greedy controller, no replay writes
        self._evaluating = False
        #: print each round's line (``--progress lines``); every round's line also goes to train.log
        self.print_lines = False
        self._saved_at = -math.inf  # the first round always writes one
        self._buffers()
        #: one line when a resume runs on another CPU or library build than the last start
        self.machine_note: str | None = None
        if resume:
            self._restore(runs.load_checkpoint(self.out / runs.CHECKPOINT))
            if record_machine:  # not for a folder opened only to evaluate it
                self.machine_note = record_start(self.out, self.episodes)
        else:
            if self.out.exists() and any(self.out.iterdir()):
                raise FileExistsError(f"{self.out}: the adaptation folder exists and is not empty "
                                      f"(use --resume to continue it, or --out DIR)")
            self.out.mkdir(parents=True, exist_ok=True)
            runs.write_json_file(self.out / ADAPT_CONFIG, dataclasses.asdict(config))
            record_start(self.out, 0)
        self.logger = MetricsLogger(self.out, tensorboard=config.tensorboard, keep_rows=self.round)

    # --- buffers and per-copy state --------------------------------------------
    def _buffers(self) -> None:
        env, n = self.env, self.config.num_envs
        self.cap = cap = 2 * env.max_steps + math.ceil(self.config.batch_transitions / n) + 2
        self.obs = ObsBuffer(env, cap, self.loaded.config.sparse and self.agent.accepts_sparse)
        self.rew_buf = np.zeros((cap, n), np.float32)
        self.forced_buf = np.zeros((cap, n), bool)
        head = self.agent.policy_output
        self._t_act = torch.zeros((cap, n, *head.action_shape), dtype=head.action_dtype)
        self.act_buf = self._t_act.numpy()
        self.features = np.zeros((n, self.feature_size), np.float32)

    def _restart_all(self) -> None:
        """New episodes everywhere, streams seeded by ``(seed, round)``."""
        n = self.config.num_envs
        self.env.reset(seed=env_seeds(self.config.seed, self.round, n))
        self.g = 0
        self.ep_start = np.zeros(n, np.int64)
        self.skill = np.full(n, -1, np.int64)  # index into self.skills; -1 = a decision is due
        self.first = np.ones(n, bool)
        self.prev_features = np.zeros((n, self.feature_size), np.float32)
        self.prev_choice = np.zeros(n, np.int64)
        self.reward_since = np.zeros(n, np.float32)
        self.ep_reward = np.zeros(n, np.float64)
        self.sub_steps = np.zeros(n, np.int64)
        self.t = np.zeros(n, np.int64)
        self.pending: list[list[tuple]] = [[] for _ in range(n)]

    # --- checkpoint -----------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "config": json.dumps(dataclasses.asdict(self.config)),
            "agent": self.agent.state_dict(),
            "optimizer": self.learner.optimizer.state_dict(),
            "curriculum": {"tasks": self.tasks, "weights": self.curriculum.state_dict()},
            "generator": self.generator.get_state(),
            "counters": {"round": self.round, "updates": self.updates, "episodes": self.episodes,
                         "transitions": self.transitions, "wall_seconds": self.wall_seconds},
            "controller": {"q": self.q.state_dict(), "target": self.target_q.state_dict(),
                           "optimizer": self.q_optimizer.state_dict(), "replay": self.replay.state_dict(),
                           "rng": json.dumps(self.rng.bit_generator.state), "q_steps": self.q_steps,
                           "q_ticks": self.q_ticks, "episodes_to_tick": self.episodes_to_tick},
        }

    def _restore(self, state: dict[str, Any]) -> None:
        self.agent.load_state_dict(state["agent"])
        self.learner.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        if "weights" in state["curriculum"]:
            self.curriculum.load_state_dict(state["curriculum"]["weights"])
        c = state["counters"]
        self.round, self.updates, self.episodes = int(c["round"]), int(c["updates"]), int(c["episodes"])
        self.transitions, self.wall_seconds = int(c["transitions"]), float(c["wall_seconds"])
        ctl = state["controller"]
        self.q.load_state_dict(ctl["q"])
        self.target_q.load_state_dict(ctl["target"])
        self.q_optimizer.load_state_dict(ctl["optimizer"])
        self.replay.load_state_dict(ctl["replay"])
        self.rng.bit_generator.state = json.loads(ctl["rng"])
        self.q_steps = int(ctl["q_steps"])
        self.q_ticks, self.episodes_to_tick = int(ctl.get("q_ticks", 0)), int(ctl.get("episodes_to_tick", 0))

    @property
    def finished(self) -> bool:
        return self.episodes >= self.config.episodes

    # --- the loop -----------------------------------------------------------------------
    def train(self) -> list[dict[str, Any]]:
        """Rounds until the episode budget is spent; returns this call's metrics rows."""
        bar = None
        if self.config.progress:
            from tqdm import tqdm
            bar = tqdm(total=self.config.episodes, initial=min(self.episodes, self.config.episodes), unit="ep",
                       dynamic_ncols=True, smoothing=0.05)
        rows = []
        try:
            while not self.finished:
                rows.append(self._round(bar))
        finally:
            if bar is not None:
                bar.close()
            self.logger.close()
        return rows

    def _round(self, bar: Any) -> dict[str, Any]:
        self.round += 1
        idx, weights = self.curriculum.weights()
        self.env.set_task_weights([self.env.spec.task_names[i] for i in idx], weights.tolist())
        self._restart_all()
        nt = self.env.num_tasks
        reward_sum, reward_n = np.zeros(nt), np.zeros(nt)
        sums = dict.fromkeys((*LOSS_KEYS, "grad_norm", "q"), 0.0)
        iterations = q_count = 0
        episodes_before = self.episodes
        start = time.perf_counter()
        for _ in range(self.config.iterations_per_round):
            batch = self.sample()
            if self.config.train_skills:
                for k, v in self.learner.update(batch).items():
                    sums[k] += v
            if self.per_task:
                loss, steps = self._per_task_steps(batch.num_episodes)
                sums["q"] += loss
                q_count += steps
            elif len(self.replay) >= self.settings.warmup:
                sample = self.replay.sample(self.settings.batch, self.rng)
                sums["q"] += q_step(self.q, self.target_q, self.q_optimizer, sample, self.settings.discount)
                self.q_steps += 1
                q_count += 1
                if self.q_steps % self.settings.target_sync == 0:
                    sync_target(self.q, self.target_q)
            self.updates += 1
            iterations += 1
            self.episodes += batch.num_episodes
            self.transitions += batch.num_transitions
            reward_sum += np.bincount(batch.episode_task, weights=batch.episode_reward, minlength=nt)
            reward_n += np.bincount(batch.episode_task, minlength=nt)
            if bar is not None:
                bar.update(min(self.episodes, self.config.episodes) - bar.n)
            if self.finished:
                break
        elapsed = time.perf_counter() - start
        self.wall_seconds += elapsed
        task_reward = {self.env.spec.task_names[i]: (float(reward_sum[i] / reward_n[i]) if reward_n[i] else None)
                       for i in self.task_idx}
        n = max(iterations, 1)
        row = {
            "round": self.round, "updates": self.updates, "episodes": self.episodes,
            "transitions": self.transitions, "wall_seconds": round(self.wall_seconds, 3),
            "episodes_per_second": round((self.episodes - episodes_before) / max(elapsed, 1e-9), 2),
            "l_max": 0, "task_reward": task_reward,
            "mean_reward": float(np.mean([0.0 if v is None else v for v in task_reward.values()])),
            "losses": {**{k: sums[k] / n for k in LOSS_KEYS}, "q": sums["q"] / max(q_count, 1)},
            "grad_norm": sums["grad_norm"] / n,
            "timing": {"round": round(elapsed, 4)},
            "epsilon": epsilon(self._clock(), self.settings),
        }
        self.curriculum.end_round(np.where(reward_n > 0, reward_sum / np.maximum(reward_n, 1), np.nan))
        self.logger.write(row)  # type: ignore[arg-type]
        if self.finished or time.monotonic() - self._saved_at >= self.config.checkpoint_seconds:
            runs.save_checkpoint(self.out / runs.CHECKPOINT, self.state_dict())  # type: ignore[arg-type]
            self._saved_at = time.monotonic()
        line = progress_line(row, self.config.episodes)
        runs.append_log_line(self.out, line)
        if self.print_lines:
            print(line, flush=True)
        if bar is not None:
            bar.set_postfix_str(f"round {self.round} reward {row['mean_reward']:.3f} eps {row['epsilon']:.2f}")
        return row

    def _clock(self) -> int:
        """What epsilon's schedule counts: iterations, or the per-task learners' ticks."""
        return self.q_ticks if self.per_task else self.updates

    def _per_task_steps(self, episodes: int) -> tuple[float, int]:
        """The authors' cadence: after every ``step_episodes`` finished episodes, every task whose replay holds
        ``warmup`` decisions takes one Q step on ``batch`` of its own; returns the summed loss and the steps."""
        assert isinstance(self.replay, PerTaskReplay)
        self.episodes_to_tick += episodes
        total, steps = 0.0, 0
        while self.episodes_to_tick >= self.settings.step_episodes:
            self.episodes_to_tick -= self.settings.step_episodes
            self.q_ticks += 1
            ready = self.replay.ready(self.settings.warmup)
            if ready:
                sample = self.replay.sample(ready, self.settings.batch, self.rng)
                total += q_step_per_task(self.q, self.target_q, self.q_optimizer, torch.tensor(ready), sample,
                                         self.settings.discount)
                self.q_steps += 1
                steps += 1
            if (self.q_ticks + 1) % self.settings.target_sync == 0:
                sync_target(self.q, self.target_q)
        return total, steps

    # --- sampling ---------------------------------------------------------------------
    @torch.no_grad()
    def sample(self) -> Batch:
        """Run the controller and skills until at least ``batch_transitions`` skill steps of finished episodes."""
        self.agent.eval()
        ends: list[tuple[int, int, int]] = []  # (copy, start, end)
        collected = 0
        while collected < self.config.batch_transitions:
            if self.g - int(self.ep_start.min()) >= self.cap:
                raise RuntimeError("adaptation ring buffer overflow (an episode outlived the buffer)")
            collected += self._decide(ends)
            collected += self._step(ends)
        self.agent.train()
        return self._build(ends)

    def _end_episode(self, i: int, end: int, ends: list[tuple[int, int, int]]) -> int:
        """Close copy ``i``'s episode (last skill step ``end``): replay its decisions, mark it for restart."""
        ends.append((i, int(self.ep_start[i]), end))
        rows = self.pending[i]
        if rows and not self._evaluating:
            self.replay.push_episode({
                "task": np.array([r[0] for r in rows], np.int64),
                "features": np.stack([r[1] for r in rows]),
                "choice": np.array([r[2] for r in rows], np.int64),
                "reward": np.array([r[3] for r in rows], np.float32),
                "next_features": np.stack([r[4] for r in rows]),
                "done": np.array([r[5] for r in rows], bool)}, success=bool(self.ep_reward[i] > 0))
        self.pending[i] = []
        return end - int(self.ep_start[i]) + 1

    def _restart(self, copies: list[int], start: int) -> None:
        mask = np.zeros(self.config.num_envs, bool)
        mask[copies] = True
        self.env.restart(mask)
        self.ep_start[mask] = start
        self.skill[mask] = -1
        self.first[mask] = True
        self.ep_reward[mask] = 0.0
        self.reward_since[mask] = 0.0
        self.sub_steps[mask] = 0
        self.t[mask] = 0

    def _decide(self, ends: list[tuple[int, int, int]]) -> int:
        """Choose a skill (or terminate) for every copy whose skill has stopped; returns the steps of ended episodes."""
        collected = 0
        zero = np.zeros(self.feature_size, np.float32)
        terminate = self.num_choices - 1
        for _ in range(2):  # the second pass: first decisions of episodes restarted by "terminate"
            rows = np.flatnonzero(self.skill < 0)
            if rows.size == 0:
                break
            feats = self.features[: rows.size]
            self.world.write_features(feats, rows)
            task = self.env.task[rows].astype(np.int64)
            q = self.q(torch.from_numpy(task), torch.from_numpy(feats))
            eps = 0.0 if self._evaluating else epsilon(self._clock(), self.settings)
            choice = choose(q, self.first[rows], eps, self.generator)
            goal = self.world.goal_reached(self.env.task)
            ended: list[int] = []
            for j, i in enumerate(rows.tolist()):
                s = feats[j].copy()
                if not self.first[i]:
                    self.pending[i].append((task[j], self.prev_features[i].copy(), int(self.prev_choice[i]),
                                            float(self.reward_since[i]), s, False))
                c = int(choice[j])
                if c == terminate:
                    r = float(self.world.goal_reward) if goal[i] else 0.0
                    self.rew_buf[(self.g - 1) % self.cap, i] += r
                    self.ep_reward[i] += r
                    self.pending[i].append((task[j], s, c, r, zero, True))
                    collected += self._end_episode(i, self.g - 1, ends)
                    ended.append(i)
                else:
                    self.skill[i] = c
                    self.prev_features[i] = s
                    self.prev_choice[i] = c
                    self.reward_since[i] = 0.0
                    self.first[i] = False
            if not ended:
                break
            self._restart(ended, self.g)
        return collected

    def _step(self, ends: list[tuple[int, int, int]]) -> int:
        """One step of every copy's skill; returns the steps of episodes it ended."""
        slot = self.g % self.cap
        self.obs.write(self.env, slot)
        self.obs.symbol[slot] = self.skills.symbols[self.skill]
        head = self.agent.policy_output
        params = self.agent.forward_policy(self.obs.view(slot))
        head.sample(params, self.generator, out=self._t_act[slot])
        action = head.env_action(self.act_buf[slot])
        stop_action = self.env.stop_action
        forced = self.sub_steps >= self.env.max_subtask_steps
        stop = forced | (action == stop_action)
        world_reward, world_done = self.world.step(np.where(stop, 0, action), ~stop)
        self.rew_buf[slot] = world_reward
        self.forced_buf[slot] = forced & (action != stop_action)
        self.reward_since += world_reward
        self.ep_reward += world_reward
        self.sub_steps = np.where(stop, 0, self.sub_steps + 1)
        self.t += 1
        self.skill[stop] = -1
        over = (self.t >= self.env.max_steps) | (world_done & ~stop)
        collected = 0
        zero = np.zeros(self.feature_size, np.float32)
        copies = np.flatnonzero(over).tolist()
        for i in copies:
            if not self.first[i]:
                self.pending[i].append((int(self.env.task[i]), self.prev_features[i].copy(), int(self.prev_choice[i]),
                                        float(self.reward_since[i]), zero, True))
            collected += self._end_episode(i, self.g, ends)
        if copies:
            self._restart(copies, self.g + 1)
        self.g += 1
        return collected

    def _build(self, ends: list[tuple[int, int, int]]) -> Batch:
        envs = np.array([e[0] for e in ends], np.int64)
        starts = np.array([e[1] for e in ends], np.int64)
        stops = np.array([e[2] for e in ends], np.int64)
        total = int((stops - starts + 1).sum())
        slots = np.empty(total, np.int64)
        cols = np.empty(total, np.int64)
        returns = np.empty(total, np.float32)
        ep_reward = np.empty(envs.shape[0], np.float64)
        gather_episodes(envs, starts, stops, self.cap, self.rew_buf, self.gamma, slots, cols, returns, ep_reward)
        return Batch(obs=self.obs.gather(slots, cols), action=torch.from_numpy(self.act_buf[slots, cols]),
                     returns=torch.from_numpy(returns), actor_mask=torch.from_numpy(~self.forced_buf[slots, cols]),
                     episode_task=self.obs.task[starts % self.cap, envs], episode_reward=ep_reward,
                     episode_length=stops - starts + 1, reward=torch.from_numpy(self.rew_buf[slots, cols]))

    # --- evaluation ---------------------------------------------------------------------
    @torch.no_grad()
    def evaluate(self, episodes: int = 1000, seed: int = 12345) -> dict[str, Any]:
        """Mean reward per adapted task over at least ``episodes`` episodes each, greedy controller, no learning.

        The skills still sample their actions (as ``sketchrl eval`` does). Run it on a
        trainer restored from its checkpoint: it changes the random streams.
        """
        if episodes < 1:
            raise ValueError(f"--evaluate must be >= 1, got {episodes}")
        self._evaluating = True
        saved_seed, saved_round = self.config.seed, self.round
        try:
            self.config.seed, self.round = int(seed), 0
            self._restart_all()
            nt = self.env.num_tasks
            reward_sum, reward_n = np.zeros(nt), np.zeros(nt)
            while reward_n[self.task_idx].min() < episodes:
                batch = self.sample()
                reward_sum += np.bincount(batch.episode_task, weights=batch.episode_reward, minlength=nt)
                reward_n += np.bincount(batch.episode_task, minlength=nt)
        finally:
            self._evaluating = False
            self.config.seed, self.round = saved_seed, saved_round
        tasks = {self.env.spec.task_names[i]: {"reward": float(reward_sum[i] / reward_n[i]),
                                               "success": float(reward_sum[i] / reward_n[i]),
                                               "episodes": int(reward_n[i])} for i in self.task_idx}
        return {"episodes": episodes, "seed": seed, "greedy": True, "tasks": tasks,
                "mean_reward": float(np.mean([t["reward"] for t in tasks.values()])),
                "mean_success": float(np.mean([t["success"] for t in tasks.values()])),
                "checkpoint_episodes": self.episodes}

    # --- what the controller learnt --------------------------------------------------
    @torch.no_grad()
    def greedy_choices(self, task: str, features: np.ndarray, first: bool = False) -> list[str]:
        """The controller's greedy choice (skill name or terminate) for feature rows of ``task``."""
        t = torch.full((features.shape[0],), self.env.spec.task_index(task), dtype=torch.int64)
        q = self.q(t, torch.from_numpy(np.asarray(features, np.float32)))
        if first:
            q[:, -1] = -torch.inf
        names = (*self.skills.names, TERMINATE)
        return [names[int(c)] for c in q.argmax(dim=1)]


def adaptation_summary(out: Path | str) -> str:
    """The last round of an adaptation folder (controller or retrained), as a small table of its tasks."""
    out = Path(out)
    rows = runs.read_metrics(out, strict=False)
    if not rows:
        return "no rounds finished"
    last = rows[-1]
    tasks = None
    for name in (ADAPT_CONFIG, runs.CONFIG):
        if (out / name).is_file():
            tasks = runs.read_json_file(out / name).get("tasks")
            break
    table = {t: last["task_reward"].get(t) for t in (tasks or last["task_reward"])}
    width = max(len("mean"), *(len(k) for k in table))
    lines = [f"after {last['episodes']} adaptation episodes ({last['updates']} iterations, "
             f"{last.get('wall_seconds', 0):.0f} s)", f"{'task':<{width}}  reward (last round)"]
    for name, r in table.items():
        lines.append(f"{name:<{width}}  {'-' if r is None else f'{r:.3f}'}")
    mean = float(np.mean([0.0 if r is None else r for r in table.values()]))
    lines.append(f"{'mean':<{width}}  {mean:.3f}")
    return "\n".join(lines)
