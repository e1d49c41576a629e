import math
import subprocess
import sys

import numpy as np
import pytest

from predictor.roadmap import load_sumo_net
from roundabout_env.scenarios import get_scenario
from roundabout_env.sumo_adapter import (
    SimulationAlreadyRunningError,
    SimulationError,
    SumoConfig,
    SumoConfigError,
    SumoFileNotFoundError,
    SumoSimulation,
    heading_to_sumo_angle,
    sumo_angle_to_heading,
)


def _config(name: str = "paper", density: str = "medium", **kw: object) -> SumoConfig:
    sc = get_scenario(name)
    kw.setdefault("route_files", (sc.routes(density),))
    return SumoConfig(sc.net_file, **kw)  # type: ignore[arg-type]


def test_angle_conversion_follows_the_design_convention() -> None:
    got = sumo_angle_to_heading(np.array([0.0, 90.0, 180.0, 270.0, 360.0, 45.0]))
    assert got == pytest.approx([math.pi / 2, 0.0, -math.pi / 2, math.pi, math.pi / 2, math.pi / 4])
    for h in np.linspace(-3.1, 3.1, 13):
        assert sumo_angle_to_heading(heading_to_sumo_angle(h)) == pytest.approx(h)


def test_importing_the_package_starts_no_sumo() -> None:
    code = (
        "import sys, roundabout_env, roundabout_env.sumo_adapter, roundabout_env.recorder; "
        "print('libsumo' in sys.modules, 'traci' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_subscriptions_read_the_same_as_polling() -> None:
    sim = SumoSimulation(_config())
    sim.start(seed=3)
    try:
        checked = 0
        for k in range(1500):
            s = sim.step()
            if k % 100 == 99 and s.ids:
                p = sim.states_by_polling()
                assert s.ids == p.ids and s.lane == p.lane
                np.testing.assert_allclose(s.xy, p.xy, atol=1e-9)
                np.testing.assert_allclose(s.heading, p.heading, atol=1e-12)
                np.testing.assert_allclose(s.speed, p.speed, atol=1e-12)
                checked += 1
        assert checked >= 10
        assert s.time == pytest.approx(150.0)
    finally:
        sim.close()


def test_heading_points_along_the_motion_and_position_is_the_centre() -> None:
    sim = SumoSimulation(_config())
    sim.start(seed=5)
    try:
        prev = None
        errors = []
        for _ in range(600):
            s = sim.step()
            if prev is not None:
                for i, vid in enumerate(s.ids):
                    if vid in prev.ids and s.speed[i] > 3 and not s.lane[i].startswith(":"):
                        j = prev.index(vid)
                        d = s.xy[i] - prev.xy[j]
                        move = math.atan2(d[1], d[0])
                        errors.append(abs(math.remainder(move - s.heading[i], 2 * math.pi)))
            prev = s
        assert len(errors) > 500
        # straight and constant-curvature stretches: the centre moves along the heading;
        # where the curvature changes (ring <-> junction) the centre slips sideways a
        # little, as a real car's centre does, so only the 99th percentile is bounded
        assert np.median(errors) < 0.01 and np.percentile(errors, 99) < 0.2
    finally:
        sim.close()


def test_second_libsumo_simulation_is_a_clear_error_and_close_frees_it() -> None:
    first = SumoSimulation(_config())
    first.start(seed=1)
    second = SumoSimulation(_config())
    try:
        with pytest.raises(SimulationAlreadyRunningError, match="one simulation per process"):
            second.start(seed=2)
        first.step()  # the first run is unharmed
        assert first.time == pytest.approx(0.1)
    finally:
        first.close()
    first.close()  # idempotent
    second.start(seed=2)
    second.step()
    second.close()


def test_traci_backend_runs_beside_libsumo_and_matches_it() -> None:
    a = SumoSimulation(_config())
    b = SumoSimulation(_config(backend="traci"))
    a.start(seed=9)
    b.start(seed=9)
    try:
        for _ in range(300):
            sa, sb = a.step(), b.step()
        assert sa.ids == sb.ids and len(sa.ids) > 0
        np.testing.assert_allclose(sa.xy, sb.xy, atol=1e-6)
    finally:
        a.close()
        b.close()


def test_state_errors_and_bad_config(tmp_path) -> None:  # type: ignore[no-untyped-def]
    sim = SumoSimulation(_config())
    with pytest.raises(SimulationError, match="not running"):
        sim.step()
    with pytest.raises(ValueError, match="seed or an rng"):
        sim.start()
    with pytest.raises(FileNotFoundError):
        SumoConfig(tmp_path / "missing.net.xml")
    with pytest.raises(ValueError, match="step_length"):
        _config(step_length=0.0)
    with pytest.raises(ValueError, match="backend"):
        _config(backend="carla")
    with pytest.raises(ValueError, match="gui=True needs"):
        _config(gui=True)


def test_bad_config_errors_are_the_adapters_own_and_name_the_path(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # the CLI prints these as one line (SumoConfigError); a plain ValueError would be a bug
    missing = tmp_path / "missing.net.xml"
    with pytest.raises(SumoFileNotFoundError, match=r"missing\.net\.xml: SUMO net file not found"):
        SumoConfig(missing)
    with pytest.raises(SumoFileNotFoundError, match=r"no\.rou\.xml"):
        _config(route_files=(tmp_path / "no.rou.xml",))
    for bad in ({"step_length": 0.0}, {"backend": "carla"}, {"gui": True},
                {"collision_action": "explode"}):  # fmt: skip
        with pytest.raises(SumoConfigError):
            _config(**bad)


def test_seed_comes_from_the_callers_rng() -> None:
    def run(rng_seed: int) -> tuple[str, ...]:
        sim = SumoSimulation(_config())
        sim.start(rng=np.random.default_rng(rng_seed))
        try:
            for _ in range(1200):
                s = sim.step()
            return s.ids + tuple(f"{v:.3f}" for v in s.xy.ravel())
        finally:
            sim.close()

    assert run(4) == run(4)
    assert run(4) != run(5)


def _route(name: str = "paper") -> tuple[str, ...]:
    road = load_sumo_net(get_scenario(name).net_file)
    return next(iter(road.od_routes().values()))


def _drive_into_stopped_car(safety_checks: bool) -> tuple[set[str], float]:
    sim = SumoSimulation(_config(route_files=()))
    sim.start(seed=1)
    route = _route()
    try:
        sim.add_vehicle("blocker", route, depart_pos=60.0)
        sim.set_speed("blocker", 0.0)
        sim.add_ego(route, depart_pos=10.0, depart_speed=10.0, safety_checks=safety_checks)
        crashed: set[str] = set()
        gap = math.inf
        for _ in range(150):
            sim.set_ego_speed(10.0)
            s = sim.step()
            crashed |= sim.colliding_vehicles()
            if "ego" in s.ids and "blocker" in s.ids:
                gap = min(
                    gap, float(np.linalg.norm(s.xy[s.index("ego")] - s.xy[s.index("blocker")]))
                )
        return crashed, gap
    finally:
        sim.close()


def test_ego_without_safety_checks_can_crash_and_the_crash_is_detected() -> None:
    crashed, _ = _drive_into_stopped_car(safety_checks=False)
    assert "ego" in crashed


def test_ego_with_safety_checks_stops_behind() -> None:
    crashed, gap = _drive_into_stopped_car(safety_checks=True)
    assert crashed == set()
    assert gap > 4.0  # about one car length centre to centre, no overlap


def test_ego_commands_are_validated() -> None:
    sim = SumoSimulation(_config(route_files=()))
    sim.start(seed=1)
    try:
        with pytest.raises(SimulationError, match="no ego"):
            sim.set_ego_speed(3.0)
        sim.add_ego(_route())
        with pytest.raises(SimulationError, match="already"):
            sim.add_ego(_route())
        for bad in (-1.0, math.nan, math.inf):
            with pytest.raises(ValueError, match="speed"):
                sim.set_ego_speed(bad)
        with pytest.raises(SimulationError, match="cannot insert"):
            sim.add_vehicle("x", ["no-such-edge"])
        sim.set_ego_speed(5.0)
        for _ in range(30):
            s = sim.step()
        assert s.speed[s.index("ego")] == pytest.approx(5.0)
    finally:
        sim.close()


def _code_of_signals(signals: int) -> int:
    """The adapter's documented reading of SUMO's signal bits, written out independently."""
    right, left, hazard = bool(signals & 1), bool(signals & 2), bool(signals & 4)
    if hazard or (right and left):
        return 0
    return 1 if right else 2 if left else 0


def test_indicators_are_sumos_signals_read_by_subscription() -> None:
    import libsumo

    sim = SumoSimulation(_config())
    sim.start(seed=3)
    try:
        codes: list[int] = []
        for k in range(1500):
            s = sim.step()
            assert s.indicator.dtype == np.int8 and s.indicator.shape == (len(s.ids),)
            if k % 10 == 9:
                truth = [_code_of_signals(libsumo.vehicle.getSignals(v)) for v in s.ids]
                np.testing.assert_array_equal(s.indicator, truth)
                np.testing.assert_array_equal(sim.states_by_polling().indicator, truth)
                codes += truth
        # SUMO signals right before every right turn (onto the ring, off it): both are seen
        assert codes.count(1) > 100 and codes.count(0) > 100
    finally:
        sim.close()


def test_hazard_lights_and_both_blinkers_read_as_no_indicator() -> None:
    import libsumo

    sim = SumoSimulation(_config())
    sim.start(seed=3)
    try:
        for _ in range(300):
            s = sim.step()
        cars = s.ids[:4]
        assert len(cars) == 4
        # TraCI's signals replace SUMO's own for the next step: emergency blinker (bit 2),
        # both blinkers, right alone, left alone
        for car, signals in zip(cars, (4, 3, 1, 2), strict=True):
            libsumo.vehicle.setSignals(car, signals)
        s = sim.step()
        assert [libsumo.vehicle.getSignals(c) & 7 for c in cars] == [4, 3, 1, 2]
        assert [int(s.indicator[s.index(c)]) for c in cars] == [0, 0, 1, 2]
    finally:
        sim.close()


def test_vehicle_states_built_by_hand_have_no_indicators_unless_given() -> None:
    from roundabout_env.sumo_adapter import VehicleStates, indicator_of_signals

    def states(**kw: object) -> VehicleStates:
        return VehicleStates(0.0, ("a", "b"), np.zeros((2, 2)), np.zeros(2), np.zeros(2),
                             ("l", "l"), np.ones(2), np.zeros(2), **kw)  # type: ignore[arg-type]  # fmt: skip

    none = states()
    assert none.indicator.dtype == np.int8
    np.testing.assert_array_equal(none.indicator, [0, 0])
    np.testing.assert_array_equal(states(indicator=[1, 2]).indicator, [1, 2])
    with pytest.raises(ValueError, match=r"indicator has shape \(3,\), expected \(2,\)"):
        states(indicator=np.zeros(3, np.int8))
    np.testing.assert_array_equal(
        indicator_of_signals([0, 1, 2, 3, 4, 5, 8, 9, 10 | 4]), [0, 1, 2, 0, 0, 0, 0, 1, 0]
    )


def test_every_backend_reads_the_same_indicators() -> None:
    sims = [SumoSimulation(_config(backend=b)) for b in ("libsumo", "process", "traci")]
    for sim in sims:
        sim.start(seed=9)
    try:
        lit = 0
        for k in range(400):
            states = [sim.step() for sim in sims]
            if k % 20 == 19:
                assert states[0].ids == states[1].ids == states[2].ids
                for other in states[1:]:
                    np.testing.assert_array_equal(other.indicator, states[0].indicator)
                lit += int(np.count_nonzero(states[0].indicator))
        assert lit > 0
    finally:
        for sim in sims:
            sim.close()
