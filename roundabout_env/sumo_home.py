"""Locate the SUMO installation of the ``eclipse-sumo`` wheel.

Users never set ``SUMO_HOME`` by hand: when it is unset, it is pointed at the wheel's
data folder here, before sumolib or libsumo look for it. This module imports neither
libsumo nor traci (that is the adapter's job); it only finds files.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path


class SumoNotFoundError(RuntimeError):
    """SUMO's binaries or data could not be found."""


def sumo_home() -> Path:
    """Return SUMO's home folder, setting ``SUMO_HOME`` from the wheel if it is unset."""
    env = os.environ.get("SUMO_HOME")
    if env and Path(env).is_dir():
        return Path(env)
    try:
        import sumo  # the eclipse-sumo wheel
    except ImportError as exc:  # pragma: no cover - a broken install
        raise SumoNotFoundError(
            "SUMO is not installed: `pip install eclipse-sumo` (a dependency of roundabout-gym)"
        ) from exc
    home = Path(sumo.SUMO_HOME)
    os.environ["SUMO_HOME"] = str(home)
    return home


def sumo_binary(name: str) -> str:
    """Return the path of SUMO's executable ``name`` (``sumo``, ``sumo-gui``, ``netconvert``)."""
    candidate = sumo_home() / "bin" / name
    if candidate.is_file():
        return str(candidate)
    found = shutil.which(name)
    if found:
        return found
    raise SumoNotFoundError(f"SUMO executable {name!r} not found in {candidate.parent} or PATH")
