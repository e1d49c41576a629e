"""scripts/experiment_prediction_value.py: the paired comparison of the observation modes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.checks import load_script

ROOT = Path(__file__).resolve().parents[1]


def _script() -> Any:
    return load_script("experiment_prediction_value")


def _episodes(outcomes: str, time: float = 20.0) -> list[dict[str, Any]]:
    """One episode per letter: s success, c collision, t timeout (seeds 0, 1, ...)."""
    word = {"s": "success", "c": "collision", "t": "timeout"}
    return [
        {"seed": i, "outcome": word[o], "time": time + i, "min_ttc": 1.0, "harsh_events": 0,
         "route": [0, 1]}
        for i, o in enumerate(outcomes)
    ]  # fmt: skip


def _doc(runs: dict[str, tuple[str, str, float]]) -> dict[str, Any]:
    return {
        "agents": {name: {"obs_mode": mode} for name, (mode, _, _) in runs.items()},
        "episodes": {name: _episodes(o, t) for name, (_, o, t) in runs.items()},
    }


def test_mode_pairs_pair_run_k_of_one_mode_with_run_k_of_the_other() -> None:
    mod = _script()
    doc = _doc({
        "scripted-predictive": ("predicted", "ssss", 20.0),  # not a trained run: left out
        "runs/dagger-truth-s0": ("truth", "sccs", 20.0),
        "runs/dagger-truth-s1": ("truth", "ssss", 21.0),
        "runs/dagger-predicted-s0": ("predicted", "ssss", 19.0),
        "runs/dagger-predicted-s1": ("predicted", "ssts", 19.0),
        "runs/dagger-measured-s0": ("measured", "ssss", 20.0),
    })  # fmt: skip
    pairs = mod.mode_pairs(doc)
    # predicted - truth, 2 runs each, 8 pairs: collisions 2/8 -> 0, successes 6/8 -> 7/8
    d = pairs["predicted - truth (2 runs each)"]
    assert d["seeds"] == 8
    assert d["collision_rate_difference"] == pytest.approx(-2 / 8)
    assert d["success_rate_difference"] == pytest.approx(1 / 8)
    # times on the 5 seeds both finished: run 0 pairs -1 s twice (seeds 0, 3); run 1 -2 s
    # on seeds 0, 1, 3
    assert d["both_succeeded"] == 5
    assert d["time_to_exit_difference"] == pytest.approx((-1 - 1 - 2 - 2 - 2) / 5)
    # measured has one run: paired with each other mode's first run (sorted by name)
    m = pairs["measured - truth (1 runs each)"]
    assert m["seeds"] == 4 and m["collision_rate_difference"] == pytest.approx(-2 / 4)
    assert "predicted - measured (1 runs each)" in pairs


def test_report_only_rewrites_results_md_from_the_json(tmp_path: Path) -> None:
    import subprocess
    import sys

    doc = _doc({
        "runs/dagger-truth-s0": ("truth", "sc", 20.0),
        "runs/dagger-predicted-s0": ("predicted", "ss", 19.0),
    })  # fmt: skip
    from agents.evaluate import EpisodeResult, summarise

    for name in doc["agents"]:
        eps = [EpisodeResult(**{**e, "route": tuple(e["route"])}) for e in doc["episodes"][name]]
        doc["agents"][name].update(summarise(eps))
    doc["paired"] = {}
    doc["env_id"] = "Roundabout-v0"
    doc["training"] = {
        "runs/dagger-truth-s0": {"obs_mode": "truth", "seed": 0, "imitation_steps": 10,
                                 "trained_timesteps": 0, "wall_seconds": 60.0},
    }  # fmt: skip
    (tmp_path / "results-Roundabout.json").write_text(json.dumps(doc))
    script = ROOT / "scripts" / "experiment_prediction_value.py"
    done = subprocess.run([sys.executable, str(script), "--out", str(tmp_path), "--report-only"],
                          cwd=ROOT, capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    md = (tmp_path / "results.md").read_text()
    assert "### Roundabout-v0" in md and "| predicted - truth (1 runs each) | +50.0" in md
    assert "| runs/dagger-truth-s0 | truth | 10 | 0 | 1.0 |" in md
    empty = tmp_path / "empty"
    empty.mkdir()
    done = subprocess.run([sys.executable, str(script), "--out", str(empty), "--report-only"],
                          cwd=ROOT, capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode != 0 and "no results-*.json to report" in done.stderr
