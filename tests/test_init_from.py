"""``--init-from RUN``: a new run starts from another run's agent weights, with everything else fresh."""

from __future__ import annotations

import json

import pytest
import torch

from sketchrl.training import runs
from sketchrl.training.trainer import Trainer
from test_sampler_forward import toy  # noqa: F401  (toy: the corridor fixture)


def test_a_run_started_from_another_has_its_weights_and_fresh_counters(toy, tmp_path):  # noqa: F811
    source = Trainer(toy(), tmp_path / "first")
    source._round(None)
    source.logger.close()
    fresh = Trainer(toy(), tmp_path / "fresh")
    assert any(not torch.equal(p, q) for p, q in zip(source.agent.parameters(), fresh.agent.parameters(), strict=True))
    stage = Trainer(toy(init_from=str(tmp_path / "first")), tmp_path / "second")
    for p, q in zip(source.agent.parameters(), stage.agent.parameters(), strict=True):
        assert torch.equal(p, q)
    assert stage.round == stage.episodes == stage.updates == 0
    assert json.loads((tmp_path / "second" / runs.CONFIG).read_text())["init_from"] == str(tmp_path / "first")
    stage._round(None)
    assert stage.round == 1


def test_init_from_refuses_another_model_or_a_missing_checkpoint(toy, tmp_path):  # noqa: F811
    source = Trainer(toy(), tmp_path / "first")
    source._round(None)
    source.logger.close()
    with pytest.raises(ValueError, match=r"--init-from .*first: its agent does not fit"):
        Trainer(toy(init_from=str(tmp_path / "first"), hidden=7), tmp_path / "other")
    with pytest.raises(ValueError, match=r"--init-from .*first: that run trained agent 'modular'"):
        Trainer(toy(init_from=str(tmp_path / "first"), agent="joint"), tmp_path / "joint")
    with pytest.raises(runs.CheckpointError, match="no checkpoint"):
        Trainer(toy(init_from=str(tmp_path / "nowhere")), tmp_path / "third")
    assert not (tmp_path / "other").exists() and not (tmp_path / "third").exists()
