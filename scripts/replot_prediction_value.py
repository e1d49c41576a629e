"""Redraw ``docs/prediction-value.png`` from the results table published in README.md.

The trained runs of ``scripts/experiment_prediction_value.py`` are not kept in the
repository (its ``results.json`` and the models live in ``runs/``), so the README's
picture of that experiment is drawn from the numbers of its README table: per agent the
observation mode, episodes and the rates, times and TTC with their 95% intervals, as the
experiment printed them (rounded to 0.1 % or 0.01 s). Rerun the experiment for fresh
numbers; its own ``results.png`` is the same chart.

    python scripts/replot_prediction_value.py [--readme README.md] [--out docs/prediction-value.png]
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

from agents.evaluate import plot

ROOT = Path(__file__).resolve().parents[1]
#: Columns of the README's table after the agent name, and how each is stored.
COLUMNS = {
    3: ("success_rate", 100.0),
    4: ("collision_rate", 100.0),
    6: ("mean_time_to_exit", 1.0),
    8: ("mean_min_ttc", 1.0),
}
HEADER = "| agent | obs | episodes | success % | collision % |"


def _with_interval(cell: str, scale: float, where: str) -> tuple[float, list[float]]:
    m = re.fullmatch(r"([-\d.]+) \[([-\d.]+), ([-\d.]+)\]", cell.strip())
    if m is None:
        raise SystemExit(f"{where}: expected 'value [low, high]', got {cell.strip()!r}")
    value, low, high = (float(x) / scale for x in m.groups())
    return value, [low, high]


def results_from_readme(text: str, source: str) -> dict[str, Any]:
    """The evaluation document (``{"agents": {...}}``) of the README's results table."""
    lines = text.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.startswith(HEADER))
    except StopIteration:
        raise SystemExit(f"{source}: no results table starting with {HEADER!r}") from None
    agents: dict[str, Any] = {}
    for n, line in enumerate(lines[start + 2 :], start=start + 3):
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        where = f"{source}:{n}"
        doc: dict[str, Any] = {"obs_mode": cells[1], "episodes": int(cells[2])}
        for col, (key, scale) in COLUMNS.items():
            doc[key], doc[key + "_ci95"] = _with_interval(cells[col], scale, where)
        agents[cells[0]] = doc
    if not agents:
        raise SystemExit(f"{source}: the results table has no rows")
    return {"agents": agents}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "prediction-value.png")
    args = ap.parse_args()
    doc = results_from_readme(args.readme.read_text(), str(args.readme))
    plot(doc, args.out)
    print(f"{len(doc['agents'])} agents from {args.readme} -> {args.out}")


if __name__ == "__main__":
    main()
