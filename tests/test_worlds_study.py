"""The robot perception studies, small: structure, and the environment's effect on time."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from chronoception.experiments.worlds_study import (
    RobotStudyConfig,
    calibrate_robot,
    environment_speed_effect,
    run_robot_study,
)


def test_quick_study_writes_results(tmp_path: Path) -> None:
    cfg = replace(
        RobotStudyConfig.quick(),
        trials=3,
        intervals_s=(5.0,),
        speed_factors=(1.0,),
        beam_counts=(2,),
    )
    res = run_robot_study(cfg, tmp_path)
    data = json.loads((tmp_path / "robot_study.json").read_text())
    assert (tmp_path / "robot_study.png").read_bytes()[:4] == b"\x89PNG"
    assert data["time_estimation"][0]["n_trials"] == 3
    assert set(data["beam_selection"][0]) >= {
        "n_beams",
        "redundancy_aware_rel_rmse",
        "fisher_rel_rmse",
    }
    assert res["calibration"]["n_beams"] == 16
    # same seed, same numbers
    again = run_robot_study(cfg, tmp_path / "again")
    assert again["time_estimation"] == res["time_estimation"]


def test_a_faster_world_is_judged_longer() -> None:
    """Calibrated at speed 1, a 10 s interval lasts longer in a world moving 2x faster than
    in one moving at half speed (paper: the environment shapes perceived time).  Measured
    on 10 recordings each: ~2.5x apart, far beyond the trial-to-trial spread of the mean."""
    cfg = replace(RobotStudyConfig.quick(), trials=10, speed_factors=(0.5, 2.0))
    cal = calibrate_robot(cfg)
    slow, fast = environment_speed_effect(cfg, cal)
    assert fast["mean_s"] > slow["mean_s"]
    se = np.hypot(slow["sd_s"], fast["sd_s"]) / np.sqrt(cfg.trials)
    assert fast["mean_s"] - slow["mean_s"] > 2 * se
