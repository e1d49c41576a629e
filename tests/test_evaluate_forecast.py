"""scripts/evaluate_forecast.py: its report, and its one-line refusals of bad options."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "evaluate_forecast.py"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, capture_output=True,
                          text=True, check=False)  # fmt: skip


def test_a_short_run_reports_every_model_asked_for() -> None:
    res = _run("--seconds", "60", "--models", "cv,interaction", "--compliance", "none")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "== cv" in out and "== interaction" in out and "== policy" not in out
    assert "calibration: " in out and "exit choice on the ring" in out
    assert "FDE at 3 s over constant velocity: interaction " in out
    # only the baseline: no empty ratio line
    res = _run("--seconds", "60", "--models", "cv", "--compliance", "none")
    assert res.returncode == 0, res.stderr
    assert "over constant velocity" not in res.stdout


def test_bad_options_and_a_recording_too_short_are_one_line_each() -> None:
    res = _run("--models", "cv,foo")
    assert res.returncode == 2 and "--models" in res.stderr.splitlines()[-1]
    assert "Traceback" not in res.stderr
    res = _run("--seconds", "10", "--models", "cv", "--compliance", "none")
    assert res.returncode == 2 and "no car made a complete passage" in res.stderr
    assert "Traceback" not in res.stderr
