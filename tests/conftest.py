"""Shared fixtures; ``--runslow`` runs the tests marked slow (skipped by default).

Generated roundabouts and the routes of user nets are cached in a folder of this test
session (``ROUNDABOUT_GYM_CACHE``), not in the user's cache, so every run builds afresh.
"""

from __future__ import annotations

import os
import tempfile

import pytest

os.environ["ROUNDABOUT_GYM_CACHE"] = tempfile.mkdtemp(prefix="roundabout-gym-test-cache-")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", default=False, help="run slow tests")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
