"""Every file the repository's text points to is in the repository."""

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: A path into one of the repository's own folders, as prose and docstrings write it.
REPO_PATH = re.compile(r"\b(?:docs|scripts|tests|roundabout_env|predictor|agents|\.ci)/[\w./-]*\w")
#: Documents that are not shipped with a clone.
FOREIGN = re.compile(r"DESIGN\.md|STYLE\.md|\.\./shared")


def _tracked_text_files() -> list[Path]:
    names = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    keep = (".py", ".md", ".toml", ".sh", ".cfg", ".txt", "")
    return [
        ROOT / n
        for n in names
        if Path(n).suffix in keep and not n.startswith("tests/data/") and (ROOT / n).is_file()
    ]


def test_every_referenced_repository_path_exists() -> None:
    missing = []
    for path in _tracked_text_files():
        text = path.read_text(errors="replace")
        for match in REPO_PATH.finditer(text):
            ref = match.group(0)
            if "<" in text[match.end() : match.end() + 1]:
                continue  # a template such as scenarios/<name>/...
            if not (ROOT / ref).exists():
                missing.append(f"{path.relative_to(ROOT)}: {ref}")
    assert not missing, "references to files that are not in the repository:\n" + "\n".join(missing)


def test_nothing_points_outside_the_repository() -> None:
    bad = [
        f"{p.relative_to(ROOT)}: {m.group(0)}"
        for p in _tracked_text_files()
        if p.name != "test_docs.py"
        for m in FOREIGN.finditer(p.read_text(errors="replace"))
    ]
    assert not bad, "\n".join(bad)
