import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from roundabout_env.scenarios import (
    DENSITIES,
    Scenario,
    UnknownScenarioError,
    get_scenario,
    scenario_names,
)
from roundabout_env.scenarios.build import SPECS, build_scenario

_HEADER = re.compile(r"<!-- generated on .*?-->", re.S)


def _normalised(path: Path) -> str:
    return _HEADER.sub("", path.read_text())


@pytest.mark.parametrize("name", list(SPECS))
def test_shipped_files_match_a_rebuild(name: str, tmp_path: Path) -> None:
    shipped = get_scenario(name).net_file.parent
    written = build_scenario(SPECS[name], tmp_path)
    assert len(written) == 3 + len(DENSITIES)
    for path in written:
        original = shipped / path.name
        assert original.is_file(), f"{original} is not shipped"
        assert _normalised(path) == _normalised(original), (
            f"{original.name} differs from a rebuild: run python scripts/build_scenarios.py"
        )


def test_required_scenarios_exist() -> None:
    assert {"paper", "two-lane", "three-arm"} <= set(scenario_names())
    paper = SPECS["paper"]
    assert paper.ring_lanes == 1 and len(paper.arm_angles) == 4
    assert paper.radius == pytest.approx(25.0) and paper.approach_length == pytest.approx(150.0)
    assert SPECS["two-lane"].ring_lanes == 2
    assert len(SPECS["three-arm"].arm_angles) == 3


@pytest.mark.parametrize("name", list(SPECS))
def test_route_files_have_flows_for_every_od_pair(name: str) -> None:
    sc = get_scenario(name)
    arms = len(SPECS[name].arm_angles)
    rates = {}
    for density in DENSITIES:
        root = ET.parse(sc.routes(density)).getroot()
        flows = root.findall("flow")
        assert len(flows) == arms * (arms - 1)  # every entry to every other exit
        vtypes = root.findall("vTypeDistribution/vType")
        assert len(vtypes) >= 3 and all(float(v.get("sigma", "0")) > 0 for v in vtypes)
        per_arm = sum(float(f.get("period")[4:-1]) for f in flows) * 3600 / arms
        rates[density] = per_arm
        assert per_arm == pytest.approx(DENSITIES[density], rel=1e-3)
    assert rates["light"] < rates["medium"] < rates["dense"]


def test_unknown_scenario_and_density_are_clear_errors() -> None:
    with pytest.raises(UnknownScenarioError, match=r"unknown scenario 'nope'.*paper"):
        get_scenario("nope")
    with pytest.raises(UnknownScenarioError, match="unknown traffic density 'heavy'"):
        get_scenario("paper").routes("heavy")


def test_scenario_from_a_user_net_generates_routes(tmp_path: Path) -> None:
    net = get_scenario("three-arm").net_file
    sc = Scenario.from_net(net)
    root = ET.parse(sc.routes("light")).getroot()
    assert len(root.findall("flow")) == 6
    with pytest.raises(FileNotFoundError):
        Scenario.from_net(tmp_path / "missing.net.xml")


def test_build_module_runs_as_a_script_for_one_name() -> None:
    # unknown names are refused without touching the shipped files
    res = subprocess.run(
        [
            sys.executable,
            str(Path(__file__).parents[1] / "scripts" / "build_scenarios.py"),
            "no-such",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 2 and "unknown scenario" in res.stderr
