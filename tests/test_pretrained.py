"""The models shipped in ``pretrained/``: each loads against its env and drives an episode."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.evaluate import agent_spec, run_episodes

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.parent for p in (ROOT / "pretrained").glob("*/config.json"))


def test_models_are_shipped_for_every_observation_mode() -> None:
    modes = {json.loads((p / "config.json").read_text())["obs_mode"] for p in SHIPPED}
    assert modes == {"truth", "measured", "predicted"}
    readme = (ROOT / "README.md").read_text()
    for p in SHIPPED:
        assert f"pretrained/{p.name}" in readme, f"README does not name pretrained/{p.name}"


@pytest.mark.parametrize("run", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_model_loads_and_drives(run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)  # as the README runs it: from the repo root
    doc = json.loads((run / "config.json").read_text())
    assert (run / "model.zip").stat().st_size < 1_000_000  # small enough to ship
    assert doc["env_options"].get("decision_features") is True
    spec = agent_spec(f"pretrained/{run.name}")
    assert spec.obs_mode == doc["obs_mode"]
    (result,) = run_episodes(spec, [0])
    assert result.outcome in {"success", "collision", "timeout"} and result.time > 0
