"""scripts/tune_agents.py: the candidates' runs, the tuning seeds, the score and the choice.

Training and evaluation are replaced by stand-ins here (the real ones are tested in
test_imitation.py and test_evaluate.py); what is tested is what the search asks of them and
what it makes of their answers.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
from pathlib import Path
from typing import Any

import pytest

from agents.evaluate import EpisodeResult
from tests.checks import load_script

ROOT = Path(__file__).resolve().parents[1]


def _script() -> Any:
    return load_script("tune_agents")


def _start_run(path: Path) -> Path:
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({
        "algo": "ppo", "obs_mode": "predicted", "env_id": "Roundabout-v0",
        "env_options": {"action_type": "discrete", "reward": {"progress": 0.02}},
        "hyperparameters": {"policy_kwargs": {"net_arch": [32, 32]}},
    }))  # fmt: skip
    (path / "model.zip").write_bytes(b"")
    return path


def test_score_is_the_mean_over_envs_of_success_minus_three_collisions() -> None:
    mod = _script()
    s = {"a": {"success_rate": 0.9, "collision_rate": 0.05},
         "b": {"success_rate": 1.0, "collision_rate": 0.0}}  # fmt: skip
    # (0.9 - 0.15 + 1.0) / 2
    assert mod.score(s) == pytest.approx(0.875)


def _fake(
    mod: Any, monkeypatch: pytest.MonkeyPatch, outcomes: dict[str, str],
    times: dict[str, float] | None = None,
) -> list[Any]:  # fmt: skip
    """Stand-ins: train records its config and writes a model; evaluate plays ``outcomes``
    (one letter per episode, in turn), each episode lasting ``times[run]`` (20 s)."""
    trained: list[Any] = []
    evaluated: list[tuple[str, str, list[int]]] = []

    def train(cfg: Any) -> dict[str, Any]:
        trained.append(cfg)
        Path(cfg.out).mkdir(parents=True)
        doc = {"algo": cfg.algo, "obs_mode": cfg.obs_mode}
        (Path(cfg.out) / "config.json").write_text(json.dumps(doc))
        (Path(cfg.out) / "model.zip").write_bytes(b"")
        return {}

    def evaluate(spec: Any, seeds: list[int], workers: int = 1) -> list[EpisodeResult]:
        evaluated.append((Path(spec.name).name, spec.env_id, list(seeds)))
        word = {"s": "success", "c": "collision", "t": "timeout"}
        name = Path(spec.name).name
        letters, t = outcomes[name], (times or {}).get(name, 20.0)
        return [EpisodeResult(seed, word[letters[i % len(letters)]], t, 2.0, 0, (0, 1))
                for i, seed in enumerate(seeds)]  # fmt: skip

    monkeypatch.setattr(mod, "train", train)
    monkeypatch.setattr(mod, "evaluate", evaluate)
    monkeypatch.setattr(mod, "agent_spec", lambda run, env_id: type(
        "Spec", (), {"name": run, "env_id": env_id})())  # fmt: skip
    return [trained, evaluated]


def test_the_search_trains_each_candidate_as_specified_and_keeps_the_best(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    mod = _script()
    start = _start_run(tmp_path / "start")
    out, record = tmp_path / "runs", tmp_path / "search.json"
    # the start run has a collision in 4 episodes, the collision-weighted PPO run none
    trained, evaluated = _fake(mod, monkeypatch, {"start": "sssc",
                                                  "ppo-lr3e-5-collision-20": "ssst",
                                                  "dqn-dagger": "sstt"})  # fmt: skip
    argv = ["tune_agents.py", "--init", str(start), "--out", str(out), "--record", str(record),
            "--episodes", "4", "--steps", "512", "--first-seed", "30000", "--dqn-rounds", "2",
            "--dqn-episodes", "5",
            "--candidates", "dagger-only,ppo-lr3e-5-collision-20,dqn-dagger"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    mod.main()
    ppo, dqn = trained
    # PPO goes on from the start run with its reward weights and the candidate's over them
    assert ppo.algo == "ppo" and ppo.init_from == str(start) and ppo.timesteps == 512
    assert dict(ppo.env_options)["reward"] == {"progress": 0.02, "collision": -20.0}
    assert dict(ppo.hyperparameters) == {"learning_rate": 3e-5, "ent_coef": 0.0}
    assert ppo.imitation is None and ppo.env_id == "Roundabout-v0"
    assert (ppo.n_envs, ppo.seed, ppo.out) == (2, 0, str(out / "ppo-lr3e-5-collision-20"))
    # DQN cannot load PPO weights: its own DAgger, with the start run's network
    assert dqn.algo == "dqn" and dqn.init_from is None and dqn.imitation is not None
    assert dict(dqn.hyperparameters)["policy_kwargs"] == {"net_arch": [32, 32]}
    assert (dqn.imitation.rounds, dqn.imitation.episodes) == (2, 5)
    assert dict(dqn.hyperparameters)["exploration_initial_eps"] == 0.1
    # every candidate scored on the same tuning seeds in both envs
    assert {(e, tuple(s)) for _, e, s in evaluated} == {
        (e, (30000, 30001, 30002, 30003)) for e in mod.SCORE_ENVS
    }
    assert len(evaluated) == 3 * len(mod.SCORE_ENVS)
    doc = json.loads(record.read_text())
    scores = {k: v["score"] for k, v in doc["candidates"].items()}
    assert scores == pytest.approx({"dagger-only": 0.0, "ppo-lr3e-5-collision-20": 0.75,
                                    "dqn-dagger": 0.5})  # fmt: skip
    assert doc["chosen"] == "ppo-lr3e-5-collision-20" and doc["tuning_seeds"] == [30000, 30003]
    assert "chosen: ppo-lr3e-5-collision-20" in capsys.readouterr().out
    assert doc["candidates"]["dagger-only"]["run"] == str(start)
    # run again: what is in the record is not trained again, unless its model is gone
    mod.main()
    assert len(trained) == 2
    shutil.rmtree(out / "ppo-lr3e-5-collision-20")
    mod.main()
    assert len(trained) == 3 and trained[-1].out == str(out / "ppo-lr3e-5-collision-20")


def test_a_tie_in_score_goes_to_the_faster_candidate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    mod = _script()
    start = _start_run(tmp_path / "start")
    _fake(mod, monkeypatch, {"start": "ssss", "ppo-lr3e-5": "ssss"},
          {"start": 30.0, "ppo-lr3e-5": 20.0})  # fmt: skip
    record = tmp_path / "search.json"
    monkeypatch.setattr(sys, "argv", [
        "tune_agents.py", "--init", str(start), "--out", str(tmp_path / "runs"), "--record",
        str(record), "--episodes", "2", "--candidates", "dagger-only,ppo-lr3e-5"])  # fmt: skip
    mod.main()
    assert json.loads(record.read_text())["chosen"] == "ppo-lr3e-5"
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
    assert rows[1].startswith("| ppo-lr3e-5 |")  # best first, after the header


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--first-seed", "150"], "must not overlap evaluation seeds"),
     (["--candidates", "ppo-lr3e-5,nope"], "unknown candidate(s) ['nope']"),
     (["dqn"], "a PPO run, not dqn")],
)  # fmt: skip
def test_the_search_refuses_evaluation_seeds_and_unknown_candidates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, extra: list[str], message: str
) -> None:
    mod = _script()
    start = _start_run(tmp_path / "start")
    if extra == ["dqn"]:  # a start run of another algorithm
        doc = json.loads((start / "config.json").read_text())
        (start / "config.json").write_text(json.dumps({**doc, "algo": "dqn"}))
        extra = []
    trained, _ = _fake(mod, monkeypatch, {})
    argv = ["tune_agents.py", "--init", str(start), "--out", str(tmp_path / "o"), "--record",
            str(tmp_path / "r.json"), *extra]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit, match=re.escape(message)):
        mod.main()
    assert not trained and not (tmp_path / "r.json").exists()


def test_bad_input_is_one_line_and_status_2() -> None:
    import subprocess

    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "tune_agents.py"), "--init", "nowhere", "--out",
         "o", "--record", "r.json", "--first-seed", "5"],
        cwd=ROOT, capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        "tune_agents.py: error: --first-seed: the tuning seeds must not overlap evaluation "
        "seeds 0-199"
    ]
