"""Copy a trained run's model and config into ``pretrained/NAME`` (what the repo ships).

Only ``model.zip`` and ``config.json`` go (no checkpoints, logs or DAgger labels); the
config's ``shipped_from`` records where it came from. ``roundabout evaluate --agent
pretrained/NAME`` then loads it from the repo root.
Usage::

    python scripts/ship_pretrained.py RUN_DIR NAME [--dest pretrained]
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from agents.train import CONFIG, MODEL, load_run_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("name")
    ap.add_argument("--dest", type=Path, default=Path("pretrained"))
    args = ap.parse_args()
    doc = load_run_config(args.run)
    model = args.run / MODEL
    if not model.is_file():
        raise SystemExit(f"{model}: no such model")
    target = args.dest / args.name
    target.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model, target / MODEL)
    doc["shipped_from"] = str(args.run)
    (target / CONFIG).write_text(json.dumps(doc, indent=2) + "\n")
    print(f"{args.run} -> {target} ({(target / MODEL).stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
