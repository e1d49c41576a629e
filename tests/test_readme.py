"""The README runs as written: its Python examples, and every command line of its bash blocks."""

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


def test_readme_environment_examples_run(tmp_path: Path) -> None:
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    env_blocks = [b for b in blocks if "gym.make" in b]
    assert len(env_blocks) == 2, "the README's environment examples: shipped, then user nets"
    res = subprocess.run([sys.executable, "-c", env_blocks[0]], cwd=ROOT, capture_output=True,
                         text=True, check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "'progress'" in res.stdout
    # the user-net example, on the nets the README's bash lines write into out/nets
    nets = tmp_path / "nets"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "external_nets.py"), str(nets)],
                   check=True, capture_output=True)  # fmt: skip
    code = env_blocks[1].replace("out/nets/", f"{nets}/")
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("ext6 6 arms, route (") and len(lines) == 4, res.stdout
    assert all(line.startswith("generated: radius ") for line in lines[1:]), res.stdout


# ------------------------------------------------------------- the README's command lines
#: The set-up lines of the README: the prerequisite (run below, without its pip set-up)
#: and the test suite itself (this test is part of it).
SETUP_LINES = ("bash scripts/demo.sh", "bash scripts/test.sh")


#: README lines a dedicated test runs as written (with more checks than an exit code), so the
#: fresh clone below leaves them out: rl_zoo3's train and enjoy (tests/test_zoo.py, 50 s).
RUN_ELSEWHERE = {"python -m rl_zoo3.": "tests/test_zoo.py"}


def readme_commands(text: str) -> list[str]:
    """Every command line of the ```bash blocks (continuations joined), set-up lines left out."""
    lines: list[str] = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        pending = ""
        for raw in block.splitlines():
            if raw.rstrip().endswith("\\"):
                pending += raw.rstrip()[:-1] + " "
                continue
            line = (pending + raw).strip()
            pending = ""
            if line and not line.startswith("#") and not line.startswith(SETUP_LINES):
                lines.append(line)
    return lines


def test_readme_commands_are_real_command_lines() -> None:
    lines = readme_commands((ROOT / "README.md").read_text())
    assert len(lines) >= 10 and lines[0] == "source .venv/bin/activate"
    for line in lines:
        command = line.split(" #")[0]
        # placeholders that cannot run as written: [--x ...], a|b alternatives, "..."
        assert not re.search(r"\[|\.\.\.|\|| N\b|NAME", command), line
        assert "out/" in command or not re.search(r"--(out|json|plot)\b", command), line


def _demo_steps(root: Path) -> str:
    """scripts/demo.sh after its set-up line: the demo and the recordings it writes."""
    text = (root / "scripts" / "demo.sh").read_text()
    _, sep, steps = text.partition("bash scripts/setup_env.sh\n")
    assert sep, "scripts/demo.sh no longer runs scripts/setup_env.sh; update this test"
    return "set -euo pipefail\n" + steps


def test_readme_command_lines_run_as_written_in_a_fresh_clone(tmp_path: Path) -> None:
    """Each README command, from a copy of the tracked files, after the demo, venv active.

    Lines in :data:`RUN_ELSEWHERE` are left to the test named there.

    The copy is of the working tree's tracked files (what a clone of it would hold once
    committed), plus the tree's numba cache (``__pycache__/*.nbi, *.nbc``, with their
    sources' times, so numba takes them as fresh). A cold cache would make every command
    compile the kernels again: with it this test took 334 s of CI's suite, without it
    about 150 s. The kernels' cold compile is what the suite's first test in the tree does
    anyway, and the benchmark scripts report it.
    """
    import os
    import shutil
    import time

    start = time.perf_counter()
    clone = tmp_path / "clone"
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode().split("\0")  # fmt: skip
    for name in filter(None, tracked):
        src = ROOT / name
        if src.is_file():  # a tracked file deleted in the working tree is left out
            (clone / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, clone / name)
    for cached in ROOT.glob("*/__pycache__/*.nb[ic]"):  # numba's cache, index and data
        rel = cached.relative_to(ROOT)
        if (clone / rel.parent.parent).is_dir():
            (clone / rel.parent).mkdir(exist_ok=True)
            shutil.copy2(cached, clone / rel)
    venv = ROOT / ".venv"
    (clone / ".venv").symlink_to(venv)  # the set-up's venv, not a new one
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "VIRTUAL_ENV")}
    # `source .venv/bin/activate`, and the clone's code ahead of the editable install's
    env.update(VIRTUAL_ENV=str(venv), PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}",
               PYTHONPATH=str(clone), MPLBACKEND="Agg")  # fmt: skip
    demo = subprocess.run(["bash", "-c", _demo_steps(clone)], cwd=clone, env=env,
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert demo.returncode == 0, f"the demo failed:\n{demo.stderr[-3000:]}"
    # what the README says the demo prints is what it prints (the demo is deterministic)
    block = re.search(r"^```\n(120 s of 'paper' traffic.*?)^```", (clone / "README.md").read_text(),
                      re.S | re.M)  # fmt: skip
    assert block, "the README no longer quotes the demo's output"
    quoted = block.group(1)
    want = quoted.strip().splitlines()
    assert demo.stdout.splitlines()[: len(want)] == want, demo.stdout
    assert (clone / "out" / "noisy.csv").is_file()
    failures, took = [], []
    for line in readme_commands((clone / "README.md").read_text()):
        elsewhere = [t for prefix, t in RUN_ELSEWHERE.items() if line.startswith(prefix)]
        if elsewhere:
            assert (ROOT / elsewhere[0]).is_file(), f"{line}: {elsewhere[0]} is gone"
            continue
        t0 = time.perf_counter()
        res = subprocess.run(["bash", "-c", line], cwd=clone, env=env, capture_output=True,
                             text=True, check=False)  # fmt: skip
        took.append(f"{time.perf_counter() - t0:6.1f} s  {line[:90]}")
        if res.returncode != 0:
            failures.append(f"exit {res.returncode}: {line}\n{res.stderr[-1500:]}")
    print(f"demo + {len(took)} README commands: {time.perf_counter() - start:.0f} s")
    print("\n".join(took))
    assert not failures, "README command lines that fail as written:\n\n" + "\n\n".join(failures)
