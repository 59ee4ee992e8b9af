"""The run folder: its files, their schema, and the one place that reads and writes them.

A run is one folder ``runs/<world>__<agent>__<seed>__<YYYYmmdd-HHMMSS>/`` (or
``--out DIR``) holding everything the run made:

``config.json``
    the full :class:`~sketchrl.training.config.TrainConfig` (a JSON object,
    one key per field); :func:`read_config` reads it strictly (unknown keys
    and bad values are errors; keys that older versions did not write take
    :data:`~sketchrl.training.config.LEGACY` values), :func:`write_config`
    writes it atomically;
``metrics.jsonl``
    one :class:`MetricsRow` per curriculum round (the last row may be a
    partial round, when the episode budget ran out inside it)::

        {"round": 1, "updates": 500, "episodes": 51234, "transitions": 1000311,
         "wall_seconds": 12.3, "episodes_per_second": 4165.4, "l_max": 2,
         "task_reward": {"make plank": 0.61, "get gem": null, ...},
         "mean_reward": 0.23,
         "losses": {"actor": ..., "critic": ..., "entropy": ...},
         "grad_norm": 3.2,
         "timing": {"sample": s, "forward": s, "backward": s, ...}}

    ``round`` counts from 1; ``updates``, ``episodes``, ``transitions`` and
    ``wall_seconds`` are cumulative since the run began (resumes included);
    ``task_reward[name]`` is the mean reward of that round's training episodes
    of the task (null when none was drawn); ``mean_reward`` is the mean over ALL
    the world's tasks, undrawn ones counting 0; ``l_max`` is the curriculum's
    maximum sketch length during the round; losses are per-transition means
    over the round; ``grad_norm`` is the mean pre-clip global gradient norm;
``train.log``
    one plain line per round (the ``--progress lines`` line: episodes, l_max,
    mean reward, episodes/s, time left), whatever the progress display, so the
    folder has a readable log even when training ran under a progress bar;
``tb/``
    TensorBoard events (``charts/...`` and ``losses/...`` scalars per round);
``checkpoint.pt``
    a :class:`CheckpointState`: model, optimiser, curriculum and RNG states at
    the last round boundary, written atomically by :func:`save_checkpoint`
    (temp file + ``os.replace``) and read by :func:`load_checkpoint` with
    ``torch.load(path, weights_only=True)``;
``eval.json``
    an :class:`EvalResult`, written by ``sketchrl eval`` (:func:`write_eval`);
``world.toml``
    the text of the world file the run started with (:func:`write_world_copy`);
    ``--resume`` refuses a world file that has changed since
    (:func:`check_world_unchanged`), and ``--world-file RUN/world.toml``
    starts a new run on the same world;
``fork.json``
    only in a run made by ``sketchrl train --fork``: ``{"source": RUN,
    "round": k, "episodes": ..., "world_file_before": ..., "world_file":
    ...}``; rows 1..k of ``metrics.jsonl`` are the source run's
    (:func:`write_fork`);
``machine.json``
    ``{"starts": [{"episodes": 0, "started": "2026-12-22T12:00:00+00:00",
    "cpu": ..., "cpu_capability": "AVX2", "torch": "2.13.0", ...}, ...]}``:
    the machine and library builds of each start and ``--resume``
    (:mod:`sketchrl.training.machine`; :func:`read_machine`,
    :func:`write_machine`), since a seed repeats a run bit for bit only on
    the same CPU and builds.

Two kinds of readers: the trainer and ``sketchrl eval`` need every field and
get errors for anything missing (:func:`read_config`, :func:`read_metrics`,
:func:`load_checkpoint`); analysis (:func:`load_run`, used by ``sketchrl
report`` and the benchmark scripts) also accepts the hand-made or older
folders it may be given: rows with only ``episodes`` and ``mean_reward``, a
config with keys missing, ``max_episodes`` for ``episodes``, and an
``eval.json`` with a flat ``task_reward`` table. Errors name the file, the
line and the key.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict, get_type_hints

import numpy as np

from sketchrl.training.config import SETTINGS_PRESETS, TrainConfig, trains_options

CONFIG = "config.json"
METRICS = "metrics.jsonl"
CHECKPOINT = "checkpoint.pt"
EVAL = "eval.json"
#: ``sketchrl zeroshot``'s result: an :class:`EvalResult` of the held-out tasks plus ``hold_out``
ZEROSHOT = "zeroshot.json"
TENSORBOARD = "tb"
LOG = "train.log"
#: a copy of the world file the run started with (``--resume`` refuses a world file that changed since)
WORLD = "world.toml"
#: the CPU and library builds of each start and resume (:mod:`sketchrl.training.machine`)
MACHINE = "machine.json"
#: how a fork began (:func:`write_fork`): the run and round it continued, and the world files before and after
FORK = "fork.json"
#: what a new run writes before its first checkpoint (a folder holding only these died in its first round)
STARTED_FILES = (CONFIG, METRICS, TENSORBOARD, LOG, WORLD, MACHINE)
#: the small files that summarise a run in a repository (no checkpoint, no TensorBoard events)
SUMMARY_FILES = (CONFIG, METRICS, EVAL, MACHINE, FORK)

#: version of the checkpoint layout; a checkpoint of another format is refused
CHECKPOINT_FORMAT = 1


class RunFolderError(ValueError):
    """A run folder is missing, or one of its files is unreadable; the message names the file (and line, key)."""

    def __init__(self, path: Path | str, message: str, line: int | None = None):
        self.path = Path(path)
        self.line = line
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        super().__init__(f"{where}: {message}")


class CheckpointError(ValueError):
    """A checkpoint is missing, truncated, corrupt or of another format."""


# --- schema --------------------------------------------------------------------
class MetricsRow(TypedDict):
    """One line of ``metrics.jsonl`` (see the module docstring for the meaning of each key)."""

    round: int
    updates: int
    episodes: int
    transitions: int
    wall_seconds: float
    episodes_per_second: float
    l_max: int
    task_reward: dict[str, float | None]
    mean_reward: float
    losses: dict[str, float]
    grad_norm: float
    timing: dict[str, float]


class TaskEval(TypedDict):
    """One task's line of an evaluation: share of successful episodes, mean reward, episode count."""

    success: float
    reward: float
    episodes: int


class EvalResult(TypedDict, total=False):
    """``eval.json``: what ``sketchrl eval`` measured (``checkpoint_episodes``: the agent's training episodes)."""

    episodes: int
    seed: int
    greedy: bool
    tasks: dict[str, TaskEval]
    mean_success: float
    mean_reward: float
    checkpoint_episodes: int
    #: True when ``tasks`` holds every task of the world (the means are over all of them)
    covers_all_tasks: bool
    #: the world's task count, so a reader can say "2 of 10 tasks"
    world_tasks: int


class Counters(TypedDict):
    round: int
    updates: int
    episodes: int
    transitions: int
    wall_seconds: float


class CheckpointState(TypedDict):
    """The top-level keys of ``checkpoint.pt`` (``format`` is added on save)."""

    config: str  # the run's config as JSON text
    agent: dict[str, Any]
    optimizer: dict[str, Any]
    curriculum: dict[str, Any]
    generator: Any  # torch.Generator state (a uint8 tensor)
    counters: Counters


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_str(value: Any) -> bool:
    return isinstance(value, str)


def _is_table(value: Any, entry: Callable[[Any], bool]) -> bool:
    return isinstance(value, dict) and all(isinstance(k, str) and entry(v) for k, v in value.items())


def _is_reward_table(value: Any) -> bool:
    return _is_table(value, lambda v: v is None or _is_number(v))


def _is_number_table(value: Any) -> bool:
    return _is_table(value, _is_number)


#: a schema type -> (type test, what the value must be)
_CHECKS: dict[Any, tuple[Callable[[Any], bool], str]] = {
    int: (_is_int, "an integer"),
    float: (_is_number, "a number"),
    dict[str, float | None]: (_is_reward_table, "an object of task -> number or null"),
    dict[str, float]: (_is_number_table, "an object of name -> number"),
}
#: key -> (type test, what the value must be) of a metrics row, from :class:`MetricsRow`
METRICS_KEYS: dict[str, tuple[Callable[[Any], bool], str]] = {
    key: _CHECKS[hint] for key, hint in get_type_hints(MetricsRow).items()}
#: what analysis needs of a row; the other keys are checked only when present
MINIMAL_METRICS_KEYS = ("episodes", "mean_reward")

#: key -> (type test, what the value must be) of the config keys analysis reads
_ANALYSIS_CONFIG_KEYS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "world": (_is_str, "a string"),
    "agent": (_is_str, "a string"),
    "critic": (_is_str, "a string"),
    "curriculum": (_is_str, "a string"),
    "seed": (lambda v: v is None or _is_int(v), "an integer"),
    "episodes": (lambda v: v is None or _is_int(v), "an integer"),
    "max_episodes": (lambda v: v is None or _is_int(v), "an integer"),
}

CHECKPOINT_KEYS = tuple(CheckpointState.__annotations__)
COUNTER_KEYS = tuple(Counters.__annotations__)


def check_metrics_row(row: Any, path: Path | str = METRICS, line: int | None = None,
                      strict: bool = True) -> MetricsRow:
    """``row`` as a :class:`MetricsRow`, or a :class:`RunFolderError` naming the file, line and key.

    ``strict``: every key must be present; otherwise only :data:`MINIMAL_METRICS_KEYS`.
    """
    if not isinstance(row, dict):
        raise RunFolderError(path, f"expected a JSON object, got {type(row).__name__}", line)
    required = METRICS_KEYS if strict else MINIMAL_METRICS_KEYS
    for key in required:
        if key not in row:
            raise RunFolderError(path, f"missing key {key!r}", line)
    for key, (ok, what) in METRICS_KEYS.items():
        if key in row and not ok(row[key]):
            raise RunFolderError(path, f"key {key!r} must be {what}, got {row[key]!r}", line)
    return row  # type: ignore[return-value]


# --- folder ----------------------------------------------------------------------
def check_run_dir(path: Path | str) -> Path:
    """``path`` as a run folder, or a clear :class:`RunFolderError` if it is not one."""
    path = Path(path)
    if not path.exists():
        raise RunFolderError(path, "no such run folder")
    if not path.is_dir():
        raise RunFolderError(path, "not a folder (give the run folder, not a file in it)")
    if not (path / CONFIG).is_file():
        raise RunFolderError(path, f"no {CONFIG}: not a run folder")
    return path


def _write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise RunFolderError(path, f"not valid JSON: {e}") from None


# --- world.toml ------------------------------------------------------------------
def write_world_copy(run_dir: Path | str, world_file: Path | str) -> None:
    """Keep the exact text of the world file a new run starts with, atomically."""
    _write_atomically(Path(run_dir) / WORLD, Path(world_file).read_text())


def write_fork(run_dir: Path | str, record: Mapping[str, Any]) -> None:
    """Record where a fork began (``fork.json``), atomically."""
    _write_atomically(Path(run_dir) / FORK, json.dumps(dict(record), indent=2) + "\n")


def check_world_unchanged(run_dir: Path | str, world_file: Path | str) -> None:
    """Refuse to resume on a world file whose text differs from the run's copy (runs without a copy pass).

    An edited world file (a reward, a cap, a geometry) would change the
    environment in the middle of the run, silently, so ``--resume`` would no
    longer continue the run it names.
    """
    copy = Path(run_dir) / WORLD
    if not copy.exists():
        return
    if copy.read_text() != Path(world_file).read_text():
        raise RunFolderError(Path(world_file), (
            f"the world file differs from the one this run started with ({copy}); resuming would change "
            f"the environment mid-run. Restore it, or start a new run on the old one with --world-file {copy}"))


# --- config.json -----------------------------------------------------------------
def read_config(run_dir: Path | str) -> TrainConfig:
    """A run's ``config.json`` as a validated :class:`TrainConfig` (what training and evaluation need)."""
    return TrainConfig.load(check_run_dir(run_dir) / CONFIG)


def write_config(run_dir: Path | str, config: TrainConfig) -> None:
    """Write ``config.json`` atomically."""
    _write_atomically(Path(run_dir) / CONFIG, json.dumps(config.to_dict(), indent=2) + "\n")


def read_config_dict(path: Path | str) -> dict[str, Any]:
    """A ``config.json`` as written, for analysis: keys may be missing; those it reads must have the right type."""
    path = Path(path)
    config = _read_json(path)
    if not isinstance(config, dict):
        raise RunFolderError(path, "expected a JSON object")
    for key, (ok, what) in _ANALYSIS_CONFIG_KEYS.items():
        if key in config and not ok(config[key]):
            raise RunFolderError(path, f"key {key!r} must be {what}, got {config[key]!r}")
    return config


# --- metrics.jsonl ---------------------------------------------------------------
def read_metrics(path: Path | str, strict: bool = True) -> list[MetricsRow]:
    """The rows of a run's ``metrics.jsonl`` (a run folder or the file itself).

    ``strict`` (the trainer's view): every line a complete row. Otherwise (analysis)
    rows need only ``episodes`` and ``mean_reward``, and a partial last line (a run
    killed mid-write) is skipped.
    """
    path = Path(path)
    if path.is_dir():
        path = path / METRICS
    if not path.is_file():
        raise RunFolderError(path.parent, f"no {METRICS}: the run has logged nothing yet")
    rows: list[MetricsRow] = []
    lines = path.read_text().splitlines()
    for lineno, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as e:
            if not strict and lineno == len(lines):
                break
            raise RunFolderError(path, f"not valid JSON: {e}", lineno) from None
        rows.append(check_metrics_row(row, path, lineno, strict))
    return rows


def append_metrics_row(file: Any, row: MetricsRow, path: Path | str = METRICS) -> None:
    """Check ``row`` and append it as one line to the open ``metrics.jsonl`` ``file``."""
    check_metrics_row(row, path)
    file.write(json.dumps(row) + "\n")
    file.flush()


def append_log_line(run_dir: Path | str, line: str) -> None:
    """Append one line to the run's ``train.log`` (human-readable; nothing reads it back)."""
    with (Path(run_dir) / LOG).open("a") as f:
        f.write(line.rstrip("\n") + "\n")


def truncate_metrics(path: Path | str, keep: int) -> None:
    """Keep only the first ``keep`` rows of ``metrics.jsonl`` (atomically); rows past them are dropped unread."""
    path = Path(path)
    lines = [line for line in path.read_text().splitlines(keepends=True) if line.strip()]
    if len(lines) == keep:
        return
    tmp = path.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(lines[:keep]))
    os.replace(tmp, path)


def last_full_round(rows: Sequence[Mapping[str, Any]], updates_per_round: int | None = None) -> int:
    """Index of the last row that is a full round (``updates_per_round`` updates; default: the largest step).

    The episode budget can end a run a few updates into its last round; that
    round's rewards come from a handful of episodes, so summaries report the
    last full round instead. Rows without ``updates`` count as full.
    """
    if not rows:
        raise ValueError("no metrics rows")
    counts = [r.get("updates") for r in rows]
    if any(c is None for c in counts):
        return len(rows) - 1
    steps = [int(counts[0])] + [int(b) - int(a) for a, b in zip(counts, counts[1:], strict=False)]
    full = updates_per_round if updates_per_round else max(steps)
    for k in range(len(rows) - 1, -1, -1):
        if steps[k] >= full:
            return k
    return len(rows) - 1


def check_metrics_for_resume(run_dir: Path | str, rounds: int, counters: Mapping[str, int]) -> str | None:
    """Before a resume trains: the first ``rounds`` rows (those the checkpoint covers) must be intact.

    Each covered line must be a complete row numbered in order, and the last one
    must carry the checkpoint's own ``updates`` and ``episodes``; otherwise a
    :class:`RunFolderError` names the line (the run is left untouched). Lines after
    them (a torn write, rounds of an interrupted run past its checkpoint) will be
    dropped: returns one line saying so, or None.
    """
    path = Path(run_dir) / METRICS
    if not path.is_file():
        if rounds:
            raise RunFolderError(path, f"missing, but the checkpoint covers {rounds} round(s); "
                                       f"cannot resume (restore the file or start a new run)")
        return None
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    fix = "cannot resume; restore the file from a backup, or start a new run"
    if len(lines) < rounds:
        raise RunFolderError(path, f"has {len(lines)} row(s) but the checkpoint covers {rounds} round(s); {fix}")
    row: Any = None
    for k in range(rounds):
        try:
            row = json.loads(lines[k])
        except json.JSONDecodeError as e:
            raise RunFolderError(path, f"row {k + 1} of the {rounds} the checkpoint covers is damaged "
                                       f"(not valid JSON: {e}); {fix}", k + 1) from None
        try:
            check_metrics_row(row, path, k + 1)
        except RunFolderError as e:
            raise RunFolderError(path, f"row {k + 1} of the {rounds} the checkpoint covers is damaged "
                                       f"({str(e).split(': ', 1)[-1]}); {fix}", k + 1) from None
        if row["round"] != k + 1:
            raise RunFolderError(path, f"row {k + 1} says round {row['round']}; rows must be rounds 1, 2, ... "
                                       f"in order; {fix}", k + 1)
    if row is not None:
        for key in ("updates", "episodes"):
            if key in counters and int(row[key]) != int(counters[key]):
                raise RunFolderError(path, f"row {rounds} has {key} {row[key]} but the checkpoint was written "
                                           f"at {key} {counters[key]}: the file is from another run or "
                                           f"was edited; {fix}", rounds)
    extra = lines[rounds:]
    if not extra:
        return None
    torn = 0
    for line in extra:
        try:
            json.loads(line)
        except json.JSONDecodeError:
            torn += 1
    parts = ([f"{torn} torn"] if torn else []) + ([f"{len(extra) - torn} past the checkpoint"]
                                                 if len(extra) > torn else [])
    return (f"resume: dropped {len(extra)} line(s) of {METRICS} after round {rounds} "
            f"({', '.join(parts)}); they are re-run from the checkpoint")


# --- eval.json -------------------------------------------------------------------
#: the folder of keyed evaluations: ``RUN/eval/<key>.json`` (:func:`eval_key`)
EVAL_DIR = "eval"


def eval_key(tasks: Sequence[str] | None, episodes: int, seed: int, greedy: bool = False,
             all_tasks: Sequence[str] | None = None) -> str:
    """The file name stem of one evaluation: its tasks, episodes per task, seed (and greedy).

    ``all__ep200__seed12345`` for every task; named tasks are joined with ``+``
    (``make_bed+make_axe__ep50__seed1``), a long list becomes a short hash.
    """
    import hashlib
    import re

    if tasks is None or (all_tasks is not None and list(tasks) == list(all_tasks)):
        part = "all"
    else:
        part = "+".join(re.sub(r"[^A-Za-z0-9.-]+", "_", t) for t in tasks)
        if len(part) > 60:
            part = f"{len(tasks)}tasks-" + hashlib.sha1("\n".join(tasks).encode()).hexdigest()[:10]
    return f"{part}__ep{episodes}__seed{seed}" + ("__greedy" if greedy else "")


def write_eval(run_dir: Path | str, result: EvalResult, key: str | None = None, out: Path | str | None = None
               ) -> list[Path]:
    """Write an evaluation atomically; returns the paths written.

    ``out``: exactly that file. Otherwise ``RUN/eval/<key>.json`` (so evaluations of
    other tasks, episodes or seeds never overwrite each other) and, when the
    evaluation covers every task of the world (``result["covers_all_tasks"]``),
    also ``RUN/eval.json``, the run's default evaluation that ``report`` reads.
    Without a ``key`` only ``RUN/eval.json`` is written (the older behaviour).
    """
    text = json.dumps(result, indent=2) + "\n"
    if out is not None:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_atomically(path, text)
        return [path]
    written = []
    if key is not None:
        folder = Path(run_dir) / EVAL_DIR
        folder.mkdir(exist_ok=True)
        written.append(folder / f"{key}.json")
        _write_atomically(written[-1], text)
    if key is None or result.get("covers_all_tasks", False):
        written.append(Path(run_dir) / EVAL)
        _write_atomically(written[-1], text)
    return written


def read_keyed_evals(run_dir: Path | str) -> dict[str, EvalResult]:
    """Every ``RUN/eval/<key>.json``, by key (sorted); unreadable ones raise :class:`RunFolderError`."""
    folder = Path(run_dir) / EVAL_DIR
    if not folder.is_dir():
        return {}
    return {p.stem: read_eval(p) for p in sorted(folder.glob("*.json"))}


def read_eval(path: Path | str) -> EvalResult:
    """An ``eval.json``, as an :class:`EvalResult` whose ``tasks`` entries all have a ``reward``.

    Also reads the older layout, a flat ``task_reward`` table (task -> number, or
    task -> {"success" | "mean": number}), which it turns into ``tasks``.
    """
    path = Path(path)
    data = _read_json(path)
    if not isinstance(data, dict):
        raise RunFolderError(path, "expected a JSON object")
    key = "task_reward" if "task_reward" in data else "tasks"
    table = data.get(key)
    result: dict[str, Any] = {k: v for k, v in data.items() if k != "task_reward"}
    if table is None:
        result.pop("tasks", None)
    elif not isinstance(table, Mapping):
        raise RunFolderError(path, f"key {key!r} must be an object of task -> result, got {table!r}")
    else:
        tasks: dict[str, dict[str, Any]] = {}
        for name, value in table.items():
            entry = dict(value) if isinstance(value, Mapping) else {}
            reward = value.get("reward", value.get("success", value.get("mean"))) if isinstance(value, Mapping) else value
            if reward is not None and not _is_number(reward):
                raise RunFolderError(path, f"key {key!r}, task {name!r}: the reward must be a number, got {reward!r}")
            entry["reward"] = reward
            tasks[name] = entry
        result["tasks"] = tasks
    for name in ("mean_reward", "mean_success"):
        if result.get(name) is not None and not _is_number(result[name]):
            raise RunFolderError(path, f"key {name!r} must be a number, got {result[name]!r}")
    return result  # type: ignore[return-value]


# --- machine.json ----------------------------------------------------------------
def read_machine(run_dir: Path | str) -> list[dict[str, Any]]:
    """The entries of a run's ``machine.json``, oldest first (none for a folder written before it existed)."""
    path = Path(run_dir) / MACHINE
    if not path.is_file():
        return []
    data = _read_json(path)
    starts = data.get("starts") if isinstance(data, dict) else None
    if not isinstance(starts, list) or not all(isinstance(s, dict) for s in starts):
        raise RunFolderError(path, 'expected {"starts": [one object per start of the run]}')
    return starts


def write_machine(run_dir: Path | str, starts: Sequence[Mapping[str, Any]]) -> None:
    """Write ``machine.json`` with these entries, oldest first (atomically)."""
    _write_atomically(Path(run_dir) / MACHINE, json.dumps({"starts": [dict(s) for s in starts]}, indent=2) + "\n")


# --- zeroshot.json and other JSON files ----------------------------------------------
def write_json_file(path: Path | str, data: Any) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically; returns the path."""
    path = Path(path)
    _write_atomically(path, json.dumps(data, indent=2) + "\n")
    return path


def read_json_file(path: Path | str) -> dict[str, Any]:
    """A JSON object from ``path`` (a :class:`RunFolderError` naming the file if missing or not an object)."""
    path = Path(path)
    if not path.is_file():
        raise RunFolderError(path, "no such file")
    data = _read_json(path)
    if not isinstance(data, dict):
        raise RunFolderError(path, "expected a JSON object")
    return data


def write_zeroshot(run_dir: Path | str, result: EvalResult, hold_out: Sequence[str]) -> Path:
    """Write ``zeroshot.json`` (the held-out tasks' evaluation, ``hold_out`` added) atomically."""
    return write_json_file(Path(run_dir) / ZEROSHOT, {**result, "hold_out": list(hold_out)})


def read_zeroshot(path: Path | str) -> EvalResult:
    """A ``zeroshot.json`` (the :func:`read_eval` layout)."""
    return read_eval(path)


# --- checkpoint.pt ---------------------------------------------------------------
def save_checkpoint(path: Path | str, state: CheckpointState) -> None:
    """Write ``state`` to ``path`` atomically (a temp file in the same folder, then ``os.replace``)."""
    import torch

    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save({"format": CHECKPOINT_FORMAT, **state}, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_checkpoint(path: Path | str) -> CheckpointState:
    """Read a checkpoint; a clear :class:`CheckpointError` if it cannot be trusted or lacks a key."""
    import pickle

    import torch

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no checkpoint (the run has not finished a round yet?)")
    try:
        # weights_only: torch's restricted unpickler; nothing in the file is ever executed
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. "pickle protocol 4": the refusal below says what matters
            state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        with path.open("rb") as f:
            head = f.read(4)
        if "global" in str(e).lower() or (head[:1] == b"\x80" and head[:2] != b"PK"):
            # a pickle naming code or classes beyond tensors and plain data, or a bare pickle
            # (torch.save, and so every sketchrl checkpoint, writes a zip archive): not ours, never unpickled
            raise CheckpointError(
                f"{path}: not a sketchrl checkpoint: it holds unsafe content (a pickle carrying objects or "
                f"code other than tensors and plain data); refusing to load it") from None
        raise CheckpointError(f"{path}: cannot read checkpoint, it is truncated or corrupt "
                              f"({_first_line(e)})") from None
    except Exception as e:  # truncated zip, garbage bytes...
        raise CheckpointError(f"{path}: cannot read checkpoint, it is truncated or corrupt "
                              f"({_first_line(e)})") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not a sketchrl checkpoint (format {CHECKPOINT_FORMAT} expected)")
    for key in CHECKPOINT_KEYS:
        if key not in state:
            raise CheckpointError(f"{path}: missing key {key!r}")
    if not isinstance(state["counters"], dict):
        raise CheckpointError(f"{path}: key 'counters' must be a dict")
    for key in COUNTER_KEYS:
        if key not in state["counters"]:
            raise CheckpointError(f"{path}: missing key 'counters.{key}'")
    return state  # type: ignore[return-value]


def _first_line(error: BaseException) -> str:
    """``Type: first line of the message``; torch's weights-only text (its advice to retry unsafely) is dropped."""
    text = str(error).strip().splitlines()[0] if str(error).strip() else ""
    if "weights_only" in text or "weights only" in text.lower():
        detail = [line.strip() for line in str(error).splitlines() if line.strip().startswith("Unsupported")]
        text = detail[0] if detail else "not a torch checkpoint"
    return f"{type(error).__name__}: {text[:200]}" if text else type(error).__name__


# --- analysis --------------------------------------------------------------------
#: the paper's settings: the trainer's defaults with the paper's synchronous, uncorrected update
#: (``--preset paper``); a run's variant is what it sets differently
DEFAULTS: dict[str, Any] = {**TrainConfig().to_dict(), **SETTINGS_PRESETS["paper"]}
DEFAULT_CRITIC: str = DEFAULTS["critic"]
DEFAULT_CURRICULUM: str = DEFAULTS["curriculum"]
#: config keys that name the run or only change its speed, never a "variant"
#: (sampler_forward and learner: the same arithmetic to float32 rounding)
NEUTRAL_KEYS = frozenset({"world", "agent", "seed", "episodes", "progress", "tensorboard", "threads", "ray", "workers",
                          "sampler_forward", "learner"})


def _number(value: Any) -> float:
    """A metric value as float; None (task never drawn) becomes NaN."""
    return math.nan if value is None else float(value)


@dataclass
class Run:
    """One run folder's contents, as analysis reads them (see :func:`load_run`)."""

    path: Path
    #: ``config.json`` as written (keys an older or hand-made folder lacks are absent)
    config: dict[str, Any]
    metrics: list[MetricsRow]
    evaluation: EvalResult | None
    #: every keyed evaluation ``RUN/eval/<key>.json`` by key (see :func:`write_eval`)
    evaluations: dict[str, EvalResult] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.name

    def _get(self, key: str, default: Any = None) -> Any:
        return self.config.get(key, default)

    @property
    def world(self) -> str:
        return str(self._get("world", "?"))

    @property
    def agent(self) -> str:
        return str(self._get("agent", "?"))

    @property
    def critic(self) -> str:
        return str(self._get("critic", DEFAULT_CRITIC))

    @property
    def curriculum(self) -> str:
        return str(self._get("curriculum", DEFAULT_CURRICULUM))

    @property
    def seed(self) -> int | None:
        seed = self._get("seed")
        return None if seed is None else int(seed)

    @property
    def target_episodes(self) -> int | None:
        value = self._get("max_episodes", self._get("episodes"))
        return None if value is None else int(value)

    def deviations(self) -> dict[str, Any]:
        """Settings that differ from the paper's (:data:`DEFAULTS`), run-naming and speed keys aside; a
        preset is one only if it sets something else (``paper``, ``fast``: not a deviation)."""
        dev = {k: v for k, v in self.config.items()
               if k in DEFAULTS and k not in NEUTRAL_KEYS and v != DEFAULTS[k]}
        name = dev.get("preset")
        if name is not None and all(k in NEUTRAL_KEYS or DEFAULTS.get(k) == v
                                    for k, v in SETTINGS_PRESETS.get(str(name), {}).items()):
            del dev["preset"]
        return dev

    @property
    def variant(self) -> str:
        """``key=value`` for every setting that differs from the paper's, else ''."""
        return " ".join(f"{k}={v}" for k, v in self.deviations().items())

    # --- curves -----------------------------------------------------------
    def episodes(self) -> np.ndarray:
        return np.array([float(r["episodes"]) for r in self.metrics])

    def transitions(self) -> np.ndarray:
        """Cumulative env steps per row (NaN where a row does not say)."""
        return np.array([_number(r.get("transitions")) for r in self.metrics])

    def mean_rewards(self) -> np.ndarray:
        return np.array([_number(r["mean_reward"]) for r in self.metrics])

    def trained_mean_rewards(self) -> np.ndarray:
        """Per row, the mean reward over the tasks drawn that round (undrawn tasks left out; NaN if none)."""
        out = []
        for row in self.metrics:
            drawn = [v for v in (row.get("task_reward") or {}).values() if v is not None]
            out.append(float(np.mean(drawn)) if drawn else math.nan)
        return np.array(out)

    def task_names(self) -> list[str]:
        names: list[str] = []
        for row in self.metrics:
            for name in row.get("task_reward") or {}:
                if name not in names:
                    names.append(name)
        return names

    def task_curve(self, task: str) -> np.ndarray:
        return np.array([_number((r.get("task_reward") or {}).get(task)) for r in self.metrics])

    def mean_completions(self) -> np.ndarray:
        """Per row, the share of episodes completed averaged over every task (a task not drawn counts 0;
        NaN for rows without ``task_completion``)."""
        out = []
        for row in self.metrics:
            table = row.get("task_completion")
            if not table:
                out.append(float("nan"))
                continue
            out.append(sum(_number(v) if v is not None else 0.0 for v in table.values()) / len(table))
        return np.array(out)

    def l_max(self) -> list[int | None]:
        """The curriculum's maximum sketch length per row (None where a row does not say)."""
        return [row.get("l_max") for row in self.metrics]

    def reward_at(self, episodes: float) -> float:
        """Mean reward of the last round logged at or before ``episodes`` (NaN before the first round)."""
        x = self.episodes()
        k = int(np.searchsorted(x, episodes, side="right")) - 1
        return math.nan if k < 0 else float(self.mean_rewards()[k])

    # --- final numbers --------------------------------------------------------
    @property
    def final_episodes(self) -> int:
        """Episodes trained (the last row, full round or not)."""
        return int(self.metrics[-1]["episodes"])

    @property
    def final_index(self) -> int:
        """Index of the row the "final" numbers come from: the last full round (:func:`last_full_round`;
        a run of the adaptation trainer, :func:`~sketchrl.training.config.trains_options`: its largest step)."""
        adapted = trains_options(str(self._get("agent", "")), str(self._get("oc_variant", "")))
        upr = None if adapted else self._get("updates_per_round")
        return last_full_round(self.metrics, int(upr) if _is_int(upr) else None)

    @property
    def final_round(self) -> int:
        """The round number of :attr:`final_index` (its position + 1 when a row has no ``round``)."""
        k = self.final_index
        return int(self.metrics[k].get("round", k + 1))

    @property
    def wall_seconds(self) -> float | None:
        """Training wall time of the whole run (the last row's; None when rows do not say)."""
        value = self.metrics[-1].get("wall_seconds")
        return None if value is None else float(value)

    @property
    def final_mean_reward(self) -> float:
        """Mean training reward over all tasks in the last full round (undrawn tasks count 0)."""
        return _number(self.metrics[self.final_index]["mean_reward"])

    def final_task_rewards(self) -> dict[str, float]:
        """Per-task training reward in the last full round (NaN: not drawn that round)."""
        last = self.metrics[self.final_index].get("task_reward") or {}
        return {name: _number(last.get(name)) for name in self.task_names()}

    def eval_coverage(self) -> str:
        """Which tasks ``eval.json``'s means cover: "all 10 tasks", "2 of 10 tasks", "" without an eval."""
        if self.evaluation is None:
            return ""
        tasks = list(self.evaluation.get("tasks") or {})
        total = self.evaluation.get("world_tasks")
        if self.evaluation.get("covers_all_tasks") or (total is not None and len(tasks) == total):
            return f"all {len(tasks)} tasks"
        if total is None:
            total = len(self.task_names()) or None
        return f"{len(tasks)} of {total} tasks" if total else f"{len(tasks)} tasks"

    def all_eval_task_rewards(self) -> dict[str, float]:
        """Per-task evaluation reward from ``eval.json`` and, for tasks it lacks, the keyed evaluations."""
        out: dict[str, float] = {}
        for result in [self.evaluation, *self.evaluations.values()]:
            for name, entry in ((result or {}).get("tasks") or {}).items():
                if name not in out and entry.get("reward") is not None:
                    out[name] = float(entry["reward"])
        return out

    def _eval_tasks(self, key: str) -> dict[str, float] | None:
        """``eval.json``'s per-task ``key`` (NaN where an entry lacks it); None when no entry has it."""
        if self.evaluation is None or "tasks" not in self.evaluation:
            return None
        if not any(key in entry for entry in self.evaluation["tasks"].values()):
            return None
        return {name: _number(entry.get(key)) for name, entry in self.evaluation["tasks"].items()}

    def _eval_mean(self, key: str) -> float | None:
        """``eval.json``'s ``mean_<key>``, else the mean of the per-task values (missing ones count 0)."""
        if self.evaluation is None:
            return None
        value = self.evaluation.get(f"mean_{key}")
        if value is not None:
            return float(value)
        tasks = self._eval_tasks(key)
        if not tasks:
            return None
        return float(np.mean([0.0 if math.isnan(v) else v for v in tasks.values()]))

    def eval_task_rewards(self) -> dict[str, float] | None:
        """Per-task evaluation reward from ``eval.json`` when present."""
        return self._eval_tasks("reward")

    def eval_mean_reward(self) -> float | None:
        return self._eval_mean("reward")

    def eval_mean_success(self) -> float | None:
        """Mean per-task success (the share of paths completed, on the cliff) from ``eval.json``."""
        return self._eval_mean("success")


def load_run(path: Path | str) -> Run:
    """Read a run folder for analysis; errors name the folder, file, line or key that is missing or broken."""
    path = check_run_dir(path)
    config = read_config_dict(path / CONFIG)
    metrics = read_metrics(path, strict=False)
    if not metrics:
        raise RunFolderError(path / METRICS, "no metrics rows: the run has not finished a round yet")
    eval_path = path / EVAL
    evaluation = read_eval(eval_path) if eval_path.exists() else None
    return Run(path, config, metrics, evaluation, read_keyed_evals(path))


def load_runs(paths: Sequence[Path | str]) -> list[Run]:
    """Read several run folders (in the order given); duplicates are read once."""
    seen: set[Path] = set()
    runs = []
    for p in paths:
        resolved = Path(p).resolve()
        if resolved in seen:
            continue
        seen.add(resolved)
        runs.append(load_run(p))
    return runs
