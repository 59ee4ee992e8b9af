"""``benchmarks/cliff_eval.py``: a committed cliff run evaluated in its own world file or another one."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("mujoco")

from bench_scripts import load_benchmark  # noqa: E402
from sketchrl.spec import WorldFileError  # noqa: E402

pytestmark = pytest.mark.mujoco

RUN = Path(__file__).resolve().parents[1] / "benchmarks" / "paper_runs" / "cliff-seg2-stage-s1"


def evaluate(monkeypatch, capsys, *extra):
    if not (RUN / "checkpoint.pt").exists():
        pytest.skip(f"{RUN} holds no checkpoint in this checkout")
    script = load_benchmark("cliff_eval")
    args = [str(RUN), "--tasks", "path 1", "--episodes", "2", "--num-envs", "2", *extra]
    monkeypatch.setattr(sys, "argv", ["cliff_eval.py", *args])
    script.main()
    return [json.loads(line) for line in capsys.readouterr().out.splitlines()]


def test_the_same_world_file_given_explicitly_gives_the_same_numbers(monkeypatch, capsys):
    own = evaluate(monkeypatch, capsys)
    explicit = evaluate(monkeypatch, capsys, "--world-file", str(RUN / "world.toml"))
    assert own[0]["task"] == "path 1" and own[0]["episodes"] == 2
    assert own[0] == explicit[0]


def test_another_world_file_is_the_one_evaluated_in(monkeypatch, capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((RUN / "world.toml").read_text().replace("[cliff]\n", "[cliff]\nstart_speed = -1\n", 1))
    with pytest.raises(WorldFileError, match="cliff.start_speed"):
        evaluate(monkeypatch, capsys, "--world-file", str(bad))
