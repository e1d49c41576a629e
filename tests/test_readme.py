"""The README's library example runs as written (on a short recording)."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from predictor.tracks import noisify, write_tracks
from roundabout_env.recorder import record
from roundabout_env.scenarios import get_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_readme_library_example_runs(tmp_path: Path) -> None:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "the README has no python example"
    tracks = record(get_scenario("paper"), 60, seed=2)
    noisy = tmp_path / "noisy.csv"
    write_tracks(noisify(tracks, rng=np.random.default_rng(2)), noisy)
    code = blocks[0].replace("out/noisy.csv", str(noisy))
    code += "\nassert len(hypotheses) == len(est.ids) > 0\nprint('ok', len(est.ids))\n"
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[-1].startswith("ok")


def test_readme_environment_example_runs() -> None:
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    env_blocks = [b for b in blocks if "gym.make" in b]
    assert env_blocks, "the README has no environment example"
    res = subprocess.run([sys.executable, "-c", env_blocks[0]], cwd=ROOT, capture_output=True,
                         text=True, check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "'progress'" in res.stdout
