"""``sketchrl train --fork RUN --world-file F --out DIR``: a run continued under another world file."""

from __future__ import annotations

import json
import shutil

import pytest

from sketchrl.training import runs
from sketchrl.training.trainer import Trainer, fork, load_run_config
from test_sampler_forward import toy  # noqa: F401  (toy: the corridor fixture)
from training_toy import stable, toy_toml


def _source(toy, tmp_path):  # noqa: F811
    run = tmp_path / "source"
    Trainer(toy(episodes=450), run).train()
    return run


def test_a_fork_on_the_same_world_is_the_resumed_run(toy, tmp_path):  # noqa: F811
    source = _source(toy, tmp_path)
    shutil.copytree(source, tmp_path / "resumed")
    resumed = Trainer(load_run_config(tmp_path / "resumed", {"episodes": 900}), tmp_path / "resumed", resume=True)
    resumed.train()
    same = tmp_path / "same.toml"
    same.write_text(toy_toml())
    forked = fork(source, tmp_path / "fork", str(same), {"episodes": 900})
    start = forked.round
    forked.train()
    rows = runs.read_metrics(tmp_path / "fork")
    assert start == len(runs.read_metrics(source)) >= 1
    assert len(rows) > start
    assert stable(rows) == stable(runs.read_metrics(tmp_path / "resumed"))
    record = json.loads((tmp_path / "fork" / runs.FORK).read_text())
    assert record["source"] == str(source) and record["round"] == start and record["world_file"] == str(same)
    assert not (source / runs.FORK).exists() and len(runs.read_metrics(source)) == start  # the source is untouched


def test_a_fork_trains_on_under_the_new_world_file(toy, tmp_path):  # noqa: F811
    source = _source(toy, tmp_path)
    capped = tmp_path / "capped.toml"
    capped.write_text(toy_toml().replace('name = "corridor"', 'name = "corridor"\nmax_steps = 2', 1))
    forked = fork(source, tmp_path / "fork", str(capped), {"episodes": 900})
    start = forked.round
    forked.train()
    rows = runs.read_metrics(tmp_path / "fork")
    assert stable(rows[:start]) == stable(runs.read_metrics(source))
    # two steps cannot reach an end from the middle of the corridor: every later episode is cut before success
    assert forked.env.max_steps == 2
    assert all(r["mean_reward"] == 0 for r in rows[start:]) and rows[start - 1]["mean_reward"] > 0
    assert (tmp_path / "fork" / runs.WORLD).read_text() == capped.read_text()
    assert load_run_config(tmp_path / "fork").world_file == str(capped)
    # the fork's own --resume continues it under its new world
    again = Trainer(load_run_config(tmp_path / "fork", {"episodes": 1200}), tmp_path / "fork", resume=True)
    assert again.round == len(rows) and again.env.max_steps == 2


def test_fork_refusals_name_the_problem_and_leave_no_folder(toy, tmp_path):  # noqa: F811
    source = _source(toy, tmp_path)
    wider = tmp_path / "wider.toml"
    wider.write_text(toy_toml().replace("width = 11", "width = 13", 1))
    with pytest.raises(ValueError, match=r"--fork .*source --world-file .*wider.toml: the source's checkpoint does not fit"):
        fork(source, tmp_path / "a", str(wider))
    assert not (tmp_path / "a").exists()
    with pytest.raises(ValueError, match=r"--seed cannot change on --resume"):
        fork(source, tmp_path / "b", str(wider), {"seed": 4})
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "x").write_text("")
    with pytest.raises(FileExistsError, match="exists and is not empty"):
        fork(source, tmp_path / "c", str(wider))
    (source / runs.CHECKPOINT).unlink()
    with pytest.raises(runs.CheckpointError, match="no checkpoint"):
        fork(source, tmp_path / "d", str(wider))
    assert not (tmp_path / "d").exists()
