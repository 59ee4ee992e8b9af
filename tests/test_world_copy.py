"""A run keeps the text of its world file; ``--resume`` refuses one that changed since."""

from __future__ import annotations

import pytest

from sketchrl.training import runs
from sketchrl.training.trainer import Trainer, resume
from test_sampler_forward import toy  # noqa: F401  (toy: the corridor fixture)


def test_a_new_run_keeps_its_world_file_and_resume_refuses_an_edited_one(toy, tmp_path):  # noqa: F811
    config = toy()
    trainer = Trainer(config, tmp_path / "run")
    trainer._round(None)
    trainer.logger.close()
    world = trainer.env.spec.path
    copy = tmp_path / "run" / runs.WORLD
    assert copy.read_text() == world.read_text()
    resume(tmp_path / "run")  # unchanged: resumes and finishes
    world.write_text(world.read_text() + "\n# an edit\n")
    with pytest.raises(runs.RunFolderError, match="differs from the one this run started with"):
        resume(tmp_path / "run")


def test_runs_from_before_the_copy_still_resume(toy, tmp_path):  # noqa: F811
    trainer = Trainer(toy(), tmp_path / "old")
    trainer._round(None)
    trainer.logger.close()
    (tmp_path / "old" / runs.WORLD).unlink()
    resumed = resume(tmp_path / "old")
    assert resumed.round > trainer.round
