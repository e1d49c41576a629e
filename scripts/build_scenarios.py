"""Rebuild the shipped scenarios' SUMO files with the eclipse-sumo wheel's netconvert.

Usage: ``python scripts/build_scenarios.py [NAME ...]`` (all scenarios by default).
``tests/test_scenarios.py`` checks that the shipped files equal a fresh rebuild.
"""

from roundabout_env.scenarios.build import main

if __name__ == "__main__":
    raise SystemExit(main())
