"""SUMO backends a client gets: a second env in one process, forked children, exit."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import roundabout_env  # noqa: F401  (registers the ids)
from predictor.roadmap import load_sumo_net
from roundabout_env import sumo_adapter as sa
from roundabout_env.scenarios import get_scenario
from roundabout_env.sumo_adapter import (
    ProcessSimulation,
    SimulationError,
    SumoConfig,
    SumoSimulation,
    VehicleStates,
)

ROOT = Path(__file__).resolve().parents[1]


def _config(**kw: object) -> SumoConfig:
    sc = get_scenario("paper")
    return SumoConfig(sc.net_file, (sc.routes("medium"),), **kw)  # type: ignore[arg-type]


def test_process_backend_gives_libsumos_traffic_while_libsumo_runs_here() -> None:
    local, remote = SumoSimulation(_config()), SumoSimulation(_config(backend="process"))
    assert isinstance(remote, ProcessSimulation) and not isinstance(local, ProcessSimulation)
    local.start(seed=4)
    remote.start(seed=4)
    try:
        a, b = local.advance(200), remote.advance(200)
        assert a.time == b.time == pytest.approx(20.0) and len(a.ids) > 3
        for _ in range(50):
            a, b = local.step(), remote.step()
        assert a.ids == b.ids and a.lane == b.lane
        np.testing.assert_array_equal(a.xy, b.xy)
        np.testing.assert_array_equal(a.speed, b.speed)
        assert remote.time == local.time
        assert remote.min_expected_vehicles() == local.min_expected_vehicles()
        car = a.ids[0]
        assert remote.vehicle_route(car) == local.vehicle_route(car)
        assert remote.vehicle_type(car) == local.vehicle_type(car)
    finally:
        local.close()
        remote.close()
    assert not remote.running


def _bare(**kw: object) -> SumoConfig:
    return SumoConfig(get_scenario("paper").net_file, (), **kw)  # type: ignore[arg-type]


def _a_route() -> tuple[str, ...]:
    return next(iter(load_sumo_net(get_scenario("paper").net_file).od_routes().values()))


def _ego_behind_a_stopped_car(backend: str) -> SumoSimulation:
    """A started SUMO with a car stopped 60 m along a route and the ego 10 m along it."""
    sim = SumoSimulation(_bare(backend=backend))
    sim.start(seed=1)
    route = _a_route()
    sim.add_vehicle("blocker", route, depart_pos=60.0)
    sim.set_speed("blocker", 0.0)
    sim.add_ego(route, depart_pos=10.0, depart_speed=10.0)
    return sim


@pytest.mark.parametrize("backend", ["libsumo", "process"])
def test_drive_ego_stops_at_the_crash_and_reports_it(backend: str) -> None:
    """A stopped car 50 m ahead of the ego at 10 m/s with no safety checks: it hits it."""
    sim = _ego_behind_a_stopped_car(backend)
    try:
        assert "ego" in sim.step().ids
        steps = sim.drive_ego([10.0] * 150)
        assert len(steps) < 150 and "ego" in steps[-1][1]  # it stopped at the crash
        assert all("ego" not in hit for _, hit in steps[:-1])
        assert sim.colliding_vehicles() == steps[-1][1]
    finally:
        sim.close()


def test_process_steps_report_their_collisions() -> None:
    sim = _ego_behind_a_stopped_car("process")
    try:
        crashed: set[str] = set()
        for _ in range(150):
            sim.set_ego_speed(10.0)
            sim.step()
            crashed |= sim.colliding_vehicles()
        assert "ego" in crashed
    finally:
        sim.close()


def test_at_exit_ends_every_helper(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sa, "_IDLE_WORKERS", [])
    monkeypatch.setattr(sa, "_ALL_WORKERS", [])
    sim = SumoSimulation(_bare(backend="process"))
    sim.start(seed=1)
    assert isinstance(sim, ProcessSimulation) and sim._worker is not None
    proc = sim._worker.proc
    sim.close()  # idle now, kept for the next simulation
    assert proc.poll() is None
    sa._at_exit()
    assert proc.poll() is not None


def test_a_forked_child_gets_no_helper_of_its_parent() -> None:
    sim = SumoSimulation(_bare(backend="process"))
    sim.start(seed=1)
    sim.close()  # its helper is idle now
    assert sa._IDLE_WORKERS
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.write(w, pickle.dumps((len(sa._IDLE_WORKERS), len(sa._ALL_WORKERS))))
        os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        got = pickle.loads(f.read())
    os.waitpid(pid, 0)
    assert got == (0, 0)


def test_the_second_env_keeps_the_step_length() -> None:
    a = gym.make("Roundabout-v0", warmup=5.0, step_length=0.05)
    b = gym.make("Roundabout-v0", warmup=5.0, step_length=0.05)
    try:
        o1, _ = a.reset(seed=3)
        o2, _ = b.reset(seed=3)
        assert b.unwrapped._sim.config.step_length == 0.05
        np.testing.assert_array_equal(o1, o2)
    finally:
        a.close()
        b.close()


def test_a_collision_in_the_step_the_ego_leaves_is_no_success() -> None:
    env = gym.make("Roundabout-v0", warmup=5.0)
    try:
        env.reset(seed=0)
        inner = env.unwrapped
        t = inner._states.time + 0.1
        gone = VehicleStates(t, (), np.zeros((0, 2)), np.zeros(0), np.zeros(0), (),
                             np.zeros(0), np.zeros(0))  # fmt: skip
        inner._sim.drive_ego = lambda speeds: [(gone, {"ego"})]
        _, _, term, _, info = env.step(2)
        assert term and info["collision"] and not info["is_success"]
    finally:
        env.close()


def test_process_backend_errors_come_back_as_the_adapters_own() -> None:
    sim = SumoSimulation(_config(backend="process"))
    with pytest.raises(SimulationError, match="not running"):
        sim.step()
    sim.start(seed=1)
    try:
        with pytest.raises(SimulationError, match="cannot insert vehicle 'x'"):
            sim.add_vehicle("x", ["no-such-edge"])
        with pytest.raises(ValueError, match="finite and >= 0"):
            sim.set_speed("x", -1.0)
        with pytest.raises(SimulationError, match="already running"):
            sim.start(seed=1)
        # an error of a call that does not wait (set_speed) comes with the next answer
        sim.set_speed("no-such-car", 3.0)
        with pytest.raises(Exception, match="no-such-car"):
            sim.step()
        sim.step()  # and only once
    finally:
        sim.close()


def test_a_dead_helper_is_a_clear_error_and_the_next_start_gets_a_new_one() -> None:
    sim = SumoSimulation(_config(backend="process"))
    sim.start(seed=1)
    assert isinstance(sim, ProcessSimulation) and sim._worker is not None
    pid = sim._worker.proc.pid
    os.kill(pid, signal.SIGKILL)
    sim._worker.proc.wait()
    with pytest.raises(SimulationError, match=rf"helper process \(pid {pid}\) ended"):
        sim.step()
    with pytest.raises(SimulationError, match="helper process"):
        sim.close()
    again = SumoSimulation(_config(backend="process"))
    again.start(seed=1)
    try:
        assert again._worker is not None and again._worker.proc.pid != pid  # type: ignore[attr-defined]
        again.step()
    finally:
        again.close()


def test_states_pickle_as_they_are() -> None:
    sim = SumoSimulation(_config())
    sim.start(seed=3)
    try:
        st = sim.advance(100)
    finally:
        sim.close()
    back = pickle.loads(pickle.dumps(st))
    assert back.ids == st.ids
    np.testing.assert_array_equal(back.xy, st.xy)


def test_a_second_env_in_this_process_runs_libsumo_in_a_helper_with_the_same_episodes() -> None:
    first = gym.make("Roundabout-v0", obs_mode="measured", warmup=10.0)
    second = gym.make("Roundabout-v0", obs_mode="measured", warmup=10.0)
    try:
        o1, _ = first.reset(seed=7)
        o2, _ = second.reset(seed=7)
        assert type(first.unwrapped._sim) is SumoSimulation
        assert isinstance(second.unwrapped._sim, ProcessSimulation)
        np.testing.assert_array_equal(o1, o2)
        for action in [3, 3, 2, 1, 0, 3, 2, 2] * 4:  # interleaved, as a sync vector steps
            r1, r2 = first.step(action), second.step(action)
            np.testing.assert_array_equal(r1[0], r2[0])
            assert r1[1:4] == r2[1:4]
            if r1[2]:
                break
    finally:
        first.close()
        second.close()


def _run(code: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=240, env=env, cwd=ROOT)  # fmt: skip


def test_children_forked_after_a_reset_run_libsumo_and_match_a_fresh_process() -> None:
    code = """
        import os, pickle, sys
        import gymnasium as gym
        import roundabout_env
        from roundabout_env.sumo_adapter import SumoSimulation
        parent = gym.make("Roundabout-v0", obs_mode="truth", warmup=10.0)
        parent.reset(seed=0)
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:
            env = gym.make("Roundabout-v0", obs_mode="truth", warmup=10.0)
            obs, _ = env.reset(seed=5)
            kind = type(env.unwrapped._sim).__name__, env.unwrapped._sim.config.backend
            obs2 = env.step(3)[0]
            env.close()
            os.write(w, pickle.dumps((kind, obs, obs2)))
            os._exit(0)
        os.close(w)
        with os.fdopen(r, "rb") as f:
            kind, obs, obs2 = pickle.loads(f.read())
        os.waitpid(pid, 0)
        parent.step(2)  # the parent's simulation is unharmed by the child's
        parent.close()
        fresh = gym.make("Roundabout-v0", obs_mode="truth", warmup=10.0)
        ref, _ = fresh.reset(seed=5)
        ref2 = fresh.step(3)[0]
        fresh.close()
        print(kind, bool((obs == ref).all() and (obs2 == ref2).all()))
    """
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "('SumoSimulation', 'libsumo') True", out.stdout


def test_envs_left_open_print_nothing_at_exit_and_leave_no_sumo_behind() -> None:
    code = """
        import gymnasium as gym
        import roundabout_env
        envs = [gym.make("Roundabout-v0", warmup=5.0, backend=b)
                for b in ("libsumo", "libsumo", "traci", "process")]
        for e in envs:
            e.reset(seed=1)
            e.step(2)
        sims = [e.unwrapped._sim for e in envs]
        print(sorted(type(s).__name__ for s in sims))
        print(sims[1]._worker.proc.pid, sims[2]._api._process.pid, sims[3]._worker.proc.pid)
    """
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stderr == "", out.stderr
    kinds, pids = out.stdout.splitlines()
    assert kinds == "['ProcessSimulation', 'ProcessSimulation', 'SumoSimulation', 'SumoSimulation']"
    left = [pid for pid in map(int, pids.split()) if _alive(pid)]
    assert not left, f"SUMO processes left running after exit: {left}"


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for a reaper does not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
