"""``sketchrl train --preset``: a preset fills fields, flags beside it override them, config.json records both."""

from __future__ import annotations

import argparse
import json

import pytest

from sketchrl.cli import main
from sketchrl.training import runs
from sketchrl.training.config import (
    SETTINGS_PRESETS,
    TrainConfig,
    add_config_arguments,
    apply_preset,
    config_from_args,
)

SMALL = ["--episodes", "150", "--num-envs", "16", "--batch-transitions", "150", "--updates-per-round", "3",
         "--hidden", "16", "--progress", "false", "--tensorboard", "false"]


def parse(*argv: str) -> TrainConfig:
    parser = argparse.ArgumentParser()
    add_config_arguments(parser)
    return config_from_args(parser.parse_args(list(argv)))


def test_the_defaults_are_the_paper_preset_with_the_fast_corrected_update_and_leave_every_new_option_off():
    cfg = TrainConfig()
    assert cfg.preset is None
    assert (cfg.advance_patience, cfg.advance_plateau, cfg.restart_below, cfg.entropy_actions) == (0, 0, 0.0, "all")
    # the defaults compute the update with the fused kernels, overlapped and corrected where that applies;
    # --preset paper computes it as the torch reference does (synchronous, uncorrected), all else equal
    assert SETTINGS_PRESETS["paper"] == {"sampler_forward": "exact", "learner": "torch", "overlap": False,
                                         "off_policy_correction": "none"}
    assert (cfg.sampler_forward, cfg.learner, cfg.overlap, cfg.off_policy_correction) == ("fused", "auto", None, "auto")
    paper = parse("--preset", "paper")
    assert {**paper.to_dict(), "preset": None} == {**cfg.to_dict(), **SETTINGS_PRESETS["paper"]}


def test_auto_settings_resolve_to_the_corrected_overlap_for_the_ac_agents_only():
    from sketchrl.agents.continuous import GaussianModularAgent
    from sketchrl.agents.joint import JointAgent
    from sketchrl.agents.modular import ModularAgent
    from sketchrl.agents.q_automaton import QAutomatonAgent

    fast = ("fused", True, "truncated-is")
    for cls in (ModularAgent, JointAgent):
        r = TrainConfig().resolve(cls)
        assert (r.learner, r.overlap, r.off_policy_correction) == fast, cls
    assert TrainConfig().resolve(ModularAgent).resolve(ModularAgent) == TrainConfig().resolve(ModularAgent)
    off = ("torch", False, "none")
    for cfg, cls in ((TrainConfig(), QAutomatonAgent),                      # its own update rule
                     (TrainConfig(world="cliff", update="ppo"), GaussianModularAgent),
                     (TrainConfig(sampler="episodes"), ModularAgent)):       # fresh episodes: nothing lags
        r = cfg.resolve(cls)
        assert (r.overlap, r.off_policy_correction) == off[1:], cls
    r = TrainConfig(sampler="episodes").resolve(ModularAgent)
    assert r.learner == "fused"  # the kernel still applies
    assert TrainConfig(critic="mlp").resolve(ModularAgent).learner == "torch"  # no kernel for an MLP critic
    # explicit values are kept
    r = TrainConfig(overlap=False, off_policy_correction="none", learner="torch").resolve(ModularAgent)
    assert (r.learner, r.overlap, r.off_policy_correction) == off
    r = TrainConfig(overlap=False).resolve(ModularAgent)
    assert (r.overlap, r.off_policy_correction) == (False, "truncated-is")


def test_a_run_records_what_auto_decided_and_an_old_config_reads_as_the_paper_update(tmp_path):
    from sketchrl.training.config import LEGACY

    for key, value in SETTINGS_PRESETS["paper"].items():
        assert LEGACY[key] == value  # a config.json from before these settings ran the paper's update
    out = tmp_path / "run"
    assert main(["train", "--world", "craft", *SMALL, "--out", str(out)]) == 0
    saved = json.loads((out / "config.json").read_text())
    assert (saved["learner"], saved["overlap"], saved["off_policy_correction"]) == ("fused", True, "truncated-is")


def test_robust_fills_its_fields_and_an_explicit_flag_overrides_one():
    cfg = parse("--preset", "robust")
    assert cfg.preset == "robust"
    for key, value in SETTINGS_PRESETS["robust"].items():
        assert getattr(cfg, key) == value
    assert (cfg.advance_patience, cfg.advance_floor, cfg.restart_below, cfg.max_restarts) == (15, 0.6, 2e-3, 3)
    cfg = parse("--preset", "robust", "--advance-patience", "10", "--seed", "4")
    assert cfg.advance_patience == 10 and cfg.seed == 4 and cfg.restart_below == 2e-3
    assert cfg.lr == TrainConfig().lr  # fields the preset does not name keep the defaults


def test_fast_names_the_fused_kernels_and_a_flag_overrides():
    cfg = parse("--preset", "fast")
    assert (cfg.sampler_forward, cfg.learner, cfg.overlap, cfg.preset) == ("fused", "fused", None, "fast")
    cfg = parse("--preset", "fast", "--learner", "torch", "--overlap", "false")
    assert (cfg.sampler_forward, cfg.learner, cfg.overlap) == ("fused", "torch", False)
    given = set(SETTINGS_PRESETS["fast"]) | {"preset", "overlap"}
    assert {k: v for k, v in cfg.to_dict().items() if k not in given} == \
        {k: v for k, v in TrainConfig().to_dict().items() if k not in given}


def test_unknown_presets_are_refused_by_name():
    with pytest.raises(ValueError, match="unknown --preset 'robustt'"):
        apply_preset(TrainConfig(), "robustt")
    with pytest.raises(ValueError, match="--preset must be one of paper, robust, fast"):
        TrainConfig(preset="quick").validate()
    with pytest.raises(SystemExit):
        parse("--preset", "quick")


@pytest.mark.parametrize(("flag", "value", "message"), [
    ("advance_patience", -1, "--advance-patience must be an integer >= 0"),
    ("advance_floor", 1.5, "--advance-floor must be in [0, 1]"),
    ("restart_below", -0.1, "--restart-below must be >= 0"),
    ("entropy_actions", "stop", "--entropy-actions must be one of all, moves"),
])
def test_new_options_are_validated(flag, value, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        TrainConfig(**{flag: value}).validate()


def test_train_with_the_robust_preset_records_the_values_and_the_name(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "--world", "craft", "--preset", "robust", "--advance-patience", "9",
                 "--out", str(out), *SMALL]) == 0
    config = json.loads((out / runs.CONFIG).read_text())
    assert config["preset"] == "robust" and config["advance_patience"] == 9
    assert config["restart_below"] == 2e-3 and config["max_restarts"] == 3
    assert runs.read_config(out).preset == "robust"


def test_an_old_config_without_the_new_keys_loads_with_them_off(tmp_path):
    data = TrainConfig().to_dict()
    for key in ("advance_patience", "advance_floor", "advance_plateau", "plateau_delta", "restart_below",
                "max_restarts", "entropy_actions", "preset"):
        del data[key]
    (tmp_path / "config.json").write_text(json.dumps(data))
    cfg = TrainConfig.load(tmp_path / "config.json")
    assert cfg.advance_patience == 0 and cfg.restart_below == 0 and cfg.entropy_actions == "all"


def test_the_robust_run_presets_train_with_the_settings_preset():
    from sketchrl.experiments.presets import preset
    args = preset("craft-modular-robust").train_args("runs", seed=2)
    assert args[args.index("--preset") + 1] == "robust" and args[args.index("--seed") + 1] == "2"
    assert preset("maze-modular-robust").world == "maze"
