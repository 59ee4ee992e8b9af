"""Each start and resume of a run records its CPU and library builds in ``machine.json``; a resume on
other ones says so, since a seed repeats a run bit for bit only on the same CPU and builds."""

from __future__ import annotations

import json

import pytest

from sketchrl.training import machine, runs
from sketchrl.training.trainer import Trainer
from test_sampler_forward import toy  # noqa: F401  (toy: the corridor fixture)


def _one_round(config, run_dir):
    trainer = Trainer(config, run_dir)
    trainer._round(None)
    trainer.logger.close()
    return trainer


def _resume(config, run_dir):
    trainer = Trainer(config, run_dir, resume=True)
    trainer.logger.close()
    return trainer


def test_cpu_model_reads_the_model_name_line(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 9654 96-Core Processor\n"
                    "processor\t: 1\nmodel name\t: AMD EPYC 9654 96-Core Processor\n")
    assert machine.cpu_model(info) == "AMD EPYC 9654 96-Core Processor"
    assert machine.cpu_model(tmp_path / "missing")  # falls back to what platform knows, never empty


def test_a_new_run_records_its_machine_and_each_resume_adds_an_entry(toy, tmp_path):  # noqa: F811
    config, run_dir = toy(), tmp_path / "run"
    first = _one_round(config, run_dir)
    starts = runs.read_machine(run_dir)
    assert len(starts) == 1 and starts[0]["episodes"] == 0
    facts = machine.machine_facts()
    assert {k: starts[0][k] for k in facts} == facts
    assert starts[0]["torch"].startswith("2.") and starts[0]["cpu_capability"]

    resumed = _resume(config, run_dir)
    starts = runs.read_machine(run_dir)
    assert [s["episodes"] for s in starts] == [0, first.episodes] and first.episodes > 0
    assert resumed.machine_note is None  # same machine, same builds


def test_a_resume_on_another_cpu_or_build_says_which_facts_differ(toy, tmp_path):  # noqa: F811
    config, run_dir = toy(), tmp_path / "run"
    _one_round(config, run_dir)
    record = run_dir / runs.MACHINE
    data = json.loads(record.read_text())
    data["starts"][-1].update(cpu="Some Other CPU", cpu_capability="AVX512", os="another kernel")
    record.write_text(json.dumps(data))

    note = _resume(config, run_dir).machine_note
    here = machine.machine_facts()
    assert note is not None and str(record) in note and "at 0 episodes" in note
    assert f"cpu: 'Some Other CPU' there, {here['cpu']!r} here" in note
    assert f"cpu_capability: 'AVX512' there, {here['cpu_capability']!r} here" in note
    assert "os:" not in note  # the kernel does not round floats
    assert len(runs.read_machine(run_dir)) == 2  # and this start is recorded too


def test_runs_from_before_the_record_resume_without_a_note(toy, tmp_path):  # noqa: F811
    config, run_dir = toy(), tmp_path / "old"
    trainer = _one_round(config, run_dir)
    (run_dir / runs.MACHINE).unlink()
    resumed = _resume(config, run_dir)
    assert resumed.machine_note is None
    assert [s["episodes"] for s in runs.read_machine(run_dir)] == [trainer.episodes]


def test_rounding_differences_count_only_rounding_keys_the_old_record_has():
    here = {"cpu": "A", "cpu_capability": "AVX2", "torch": "2.13.0", "numpy": "2.4.6", "os": "x"}
    assert machine.rounding_differences({"cpu": "A", "os": "y"}, here) == []
    assert machine.rounding_differences({"numpy": "2.3.0"}, here) == ["numpy: '2.3.0' there, '2.4.6' here"]
    assert machine.rounding_differences({"mujoco": "3.1"}, here) == ["mujoco: '3.1' there, None here"]


@pytest.mark.parametrize("text", ["{not json", '{"starts": {"cpu": "A"}}', '["cpu"]'])
def test_a_broken_machine_record_is_named(tmp_path, text):
    (tmp_path / runs.MACHINE).write_text(text)
    with pytest.raises(runs.RunFolderError, match=runs.MACHINE):
        runs.read_machine(tmp_path)
