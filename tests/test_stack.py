"""The prediction stack: one loop, the old answers, the route context, births and ends."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from predictor.champ import ChampParams
from predictor.forecast import PREVIOUS_MODEL, forecast_table
from predictor.policies import ESTIMATE_RESIDUALS, POLICY_NAMES
from predictor.roadmap import RoadMap, load_sumo_net
from predictor.segmentation import segment_tracks
from predictor.stack import PredictionStack, StackError
from predictor.tracker import FilterParams
from predictor.tracks import Tracks
from roundabout_env.scenarios import get_scenario
from roundabout_env.scenarios.build import RoundaboutSpec, build_net

REFERENCE = Path(__file__).parent / "data" / "stack_reference.npz"
SCENARIOS = ("paper", "two-lane", "three-arm")


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    with np.load(REFERENCE) as data:
        return {k: data[k] for k in data.files}


def _road(name: str) -> RoadMap:
    return load_sumo_net(get_scenario(name).net_file)


def _measurements(ref: dict[str, np.ndarray], name: str, rows: np.ndarray | None = None) -> Tracks:
    z = ref[f"{name}/meas_z"]
    sel = slice(None) if rows is None else rows
    return Tracks(
        track_id=ref[f"{name}/meas_id"][sel],
        time=ref[f"{name}/meas_time"][sel],
        x=z[sel, 0],
        y=z[sel, 1],
        heading=z[sel, 2],
    )


@pytest.mark.parametrize("name", SCENARIOS)
def test_frames_give_the_old_trackers_estimates(reference: dict, name: str) -> None:
    """The stack's tracker output equals the per-car loop's, frame by frame (1e-9).

    The reference loop let a track time out 1 s after its last measurement; frames()
    ends each track right after its last row, so the reference has a few predict-only
    rows more: every row of the stack must be in it, and match.
    """
    ref = reference
    stack = PredictionStack(_road(name), float(ref[f"{name}/dt"]), filter_params=REFERENCE_AID)
    got: dict[tuple[int, str], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for f, step in enumerate(stack.frames(_measurements(ref, name))):
        fr = step.frame
        for i, car in enumerate(fr.ids):
            got[(f, car)] = (fr.x[i], fr.P[i], fr.mode_probabilities[i])
    index = {
        (int(f), str(c)): j
        for j, (f, c) in enumerate(zip(ref[f"{name}/frame"], ref[f"{name}/id"], strict=True))
    }
    assert set(got) <= set(index) and len(got) > 0.9 * len(index)
    rows = [index[key] for key in got]
    for k, name_ in enumerate(("x", "P", "mu")):
        new = np.array([v[k] for v in got.values()])
        np.testing.assert_allclose(new, ref[f"{name}/{name_}"][rows], rtol=0, atol=1e-9)


#: The residual model and stop speed the reference was recorded with: fixed scales, no
#: heading offset, 0.6 s lookahead, samples below 0.3 m/s left out.
FIXED_SCALE = dataclasses.replace(
    ESTIMATE_RESIDUALS, scale=False, heading_offset=False, lookahead_time=0.6
)
REFERENCE_CHAMP = ChampParams(stop_speed=0.3)
#: The map aid's settings of the reference (before they were retuned on recorded traffic).
REFERENCE_AID = FilterParams(lane_std=0.3, lane_bias_limit=0.6)


@pytest.mark.parametrize("name", SCENARIOS)
def test_causal_segment_command_gives_the_old_answers(reference: dict, name: str) -> None:
    """``segment --causal --online`` through the stack equals the old per-track loop."""
    ref = reference
    rows = ref[f"{name}/cli_rows"]
    tracks = _measurements(ref, name, rows)
    seg = segment_tracks(tracks, _road(name), source="causal", online=True,
                         policy_params=FIXED_SCALE, champ=REFERENCE_CHAMP,
                         filter_params=REFERENCE_AID)  # fmt: skip
    policy = np.array([POLICY_NAMES.index(p) for p in seg.policy])
    np.testing.assert_array_equal(policy, ref[f"{name}/cli_policy"])
    np.testing.assert_array_equal(seg.column("changepoint"), ref[f"{name}/cli_changepoint"])
    online = np.array([POLICY_NAMES.index(p) for p in seg.column("online_policy")])
    np.testing.assert_array_equal(online, ref[f"{name}/cli_online_policy"])
    np.testing.assert_allclose(
        seg.column("online_probability"), ref[f"{name}/cli_online_probability"], atol=1e-9
    )


@pytest.mark.parametrize("name", SCENARIOS)
def test_forecast_command_gives_the_old_answers(reference: dict, name: str) -> None:
    """``forecast`` through the stack: the old per-track loop's answers, but for the exit prior.

    Same forecast origins; every hypothesis both give has the same trajectory and spread;
    cars off the ring (on an exit: ``lane_keep``; on an approach: one hypothesis per other
    exit) the same hypotheses and probabilities. Ring cars' hypotheses and probabilities
    may differ: the old loop counted exits passed at every change of
    the matched lane's kind, which the estimates' flickering matches inflated (see
    ``test_context_holds_on_noisy_estimates``).
    """
    ref = reference
    tracks = _measurements(ref, name, ref[f"{name}/cli_rows"])
    old_model = PREVIOUS_MODEL
    rows = forecast_table(
        tracks, _road(name), every=1.0, filter_params=REFERENCE_AID, params=old_model
    )

    def table(track, t0, hyp, prob, xy):  # (track, t0) -> {hypothesis: (p, rows (30, 6))}
        out: dict = {}
        for i in range(len(track)):
            out.setdefault((str(track[i]), round(float(t0[i]), 6)), {}).setdefault(
                str(hyp[i]), [float(prob[i]), []]
            )[1].append(xy[i])
        return out

    new = table([r.track_id for r in rows], [r.t0 for r in rows], [r.hypothesis for r in rows],
                [r.probability for r in rows],
                [(r.time, r.x, r.y, r.std_x, r.std_y, r.cov_xy) for r in rows])  # fmt: skip
    old = table(ref[f"{name}/cli_fc_track"], ref[f"{name}/cli_fc_t0"], ref[f"{name}/cli_fc_name"],
                ref[f"{name}/cli_fc_prob"], ref[f"{name}/cli_fc_xy"])  # fmt: skip
    assert set(new) == set(old)
    common = off_ring = 0
    for key, hyps in old.items():
        for hyp, (_, traj) in hyps.items():
            if hyp in new[key]:
                common += 1
                np.testing.assert_allclose(new[key][hyp][1], traj, atol=1e-7, err_msg=str(key))
        if "lane_keep" in hyps or (len(hyps) >= 2 and "stay" not in hyps):  # exit or approach
            off_ring += 1
            assert {h: p for h, (p, _) in new[key].items()} == pytest.approx(
                {h: p for h, (p, _) in hyps.items()}, abs=1e-9
            ), key
    assert common >= 0.9 * sum(len(h) for h in old.values())
    assert off_ring >= 0.5 * len(old)


def _route_track(road: RoadMap, entry: int, exit_: int, speed: float = 8.0) -> Tracks:
    """A clean track along the centrelines of the route from arm ``entry`` to ``exit_``.

    Its ``lane_id`` column is the lane of the route each sample is on.
    """
    edges = road.od_routes()[(entry, exit_)]
    chain = [f"{edges[0]}_0"]
    for edge in edges[1:]:
        nxt = f"{edge}_0"
        conn = next(c for c in road.connections if c.from_lane == chain[-1] and c.to_lane == nxt)
        chain += [*conn.via, nxt]
    pts = np.vstack([road.lane(v).shape for v in chain])
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
    pts = pts[keep]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    t = np.arange(0.0, s[-1] / speed, 0.1)
    x, y = np.interp(t * speed, s, pts[:, 0]), np.interp(t * speed, s, pts[:, 1])
    heading = np.arctan2(np.gradient(y), np.gradient(x))
    ends = np.cumsum([road.lane(v).length for v in chain])
    lane = np.array(chain)[np.minimum(np.searchsorted(ends, t * speed), len(chain) - 1)]
    n = len(t)
    return Tracks(np.full(n, "car"), t, x, y, heading, speed=np.full(n, speed), lane_id=lane)


@pytest.mark.parametrize("name", SCENARIOS)
def test_context_counts_the_exits_a_car_passes_and_keeps_its_entry_arm(name: str) -> None:
    """On every route of every shipped map: entry arm = origin, exits passed counted by hand.

    A car from arm a to arm b (arms counter-clockwise, traffic counter-clockwise, every arm
    with an exit on these maps) passes (b - a) mod n - 1 exits.
    """
    road = _road(name)
    n = len(road.arms)
    for entry, exit_ in sorted(road.od_routes()):
        stack = PredictionStack(road, 0.1, filtered=False)
        passed, arms = [], set()
        for step in stack.frames(_route_track(road, entry, exit_)):
            f = step.frame
            passed.append(int(f.exits_passed[0]))
            arms.add(int(f.entry_arm[0]))
        assert arms == {entry}, (entry, exit_)
        assert passed[-1] == (exit_ - entry) % n - 1, (entry, exit_)
        assert np.all(np.diff(passed) >= 0) and passed[0] == 0


@pytest.mark.parametrize("name", SCENARIOS)
def test_context_holds_on_noisy_estimates(name: str) -> None:
    """Through the tracker, on the paper's noise: the exits passed of ring samples are right.

    The estimates' lane matches flicker where lanes overlap (the fork of an exit, the
    merge of an entry); counting each change of lane kind (the rule that fits clean
    labels) got 40% of ring samples wrong on the paper scenario. Truth here: the
    ground-truth rule on the lanes the car really drove.
    """
    from predictor.exit_intent import exits_passed

    road = _road(name)
    rng = np.random.default_rng(7)
    right, total = {"ring": 0, "exit": 0}, {"ring": 0, "exit": 0}
    for entry, exit_ in sorted(road.od_routes()):
        track = _route_track(road, entry, exit_)
        noise = rng.standard_normal((len(track), 3)) * 0.5
        noisy = track.replace(x=track.x + noise[:, 0], y=track.y + noise[:, 1],
                              heading=track.heading + noise[:, 2])  # fmt: skip
        kinds = [road.lane(str(v)).kind for v in track.lane_id]
        stack = PredictionStack(road, 0.1)
        for step in stack.frames(noisy):
            for i, row in enumerate(step.car_rows.tolist()):
                if row >= 0 and kinds[row] in ("ring", "exit_connection", "exit"):
                    where = "ring" if kinds[row] == "ring" else "exit"
                    total[where] += 1
                    got = int(step.frame.exits_passed[i])
                    right[where] += got == exits_passed(kinds[: row + 1])
                    assert int(step.frame.entry_arm[i]) == entry
    # on the ring, and after leaving: the exit taken is not counted as passed
    assert total["ring"] > 250 and total["exit"] > 500
    assert right["ring"] / total["ring"] >= 0.98, right
    assert right["exit"] / total["exit"] >= 0.95, right


def test_merge_probability_follows_champ_and_the_lanes() -> None:
    """P(merge) is CHAMP's posterior of merge, high on junction connections, low elsewhere."""
    from predictor.champ import merge_probability

    road = _road("paper")
    agree = total = 0
    for entry, exit_ in ((0, 2), (1, 0), (3, 1)):
        track = _route_track(road, entry, exit_)
        stack = PredictionStack(road, 0.1, filtered=False)
        for step in stack.frames(track):
            f = step.frame
            p = float(f.merge_probability[0])
            assert p == merge_probability(f.policies[0], float(f.posterior[0]))
            assert f.contexts()[0].merge_probability == p
            truth = road.lane(str(track.lane_id[step.car_rows[0]])).policy == "merge"
            agree += (p > 0.5) == truth
            total += 1
    assert agree / total >= 0.9, agree / total


def test_a_new_car_in_a_reused_slot_starts_with_a_clean_context() -> None:
    road = _road("paper")
    stack = PredictionStack(road, 0.1, filtered=False)
    first = _route_track(road, 0, 2)
    for k in range(len(first)):
        stack.observe(k * 0.1, ["a"], np.array([[first.x[k], first.y[k], first.heading[k], 8.0,
                                                 0.0]]))  # fmt: skip
    assert int(stack.frame.exits_passed[0]) == 1
    stack.end_track("a")
    second = _route_track(road, 1, 3)
    t = len(first) * 0.1
    f = stack.observe(t, ["b"], np.array([[second.x[0], second.y[0], second.heading[0], 8.0, 0.0]]))
    assert (int(f.entry_arm[0]), int(f.exits_passed[0])) == (1, 0)


def test_births_replay_the_buffered_samples_and_ends_return_segments() -> None:
    road = _road("paper")
    track = _route_track(road, 0, 2)
    noisy = track.replace(
        x=track.x + np.random.default_rng(1).normal(0, 0.3, len(track)),
        y=track.y + np.random.default_rng(2).normal(0, 0.3, len(track)),
    )
    stack = PredictionStack(road, 0.1)
    assert stack.champ is not None
    births, ended, frames = {}, {}, 0
    for step in stack.frames(noisy):
        births.update(step.frame.births)
        ended.update(step.ended)
        frames += 1
        if step.frame.ids and not ended:
            # every sample of the car so far went through CHAMP: the buffered ones too
            assert stack.champ.samples("car") == frames
    init = stack.tracker.params.init_samples if stack.tracker else 0
    assert list(births) == ["car"] and len(births["car"].times) == init
    assert len(births["car"].policy) == init - 1
    assert list(ended) == ["car"] and stack.track_ids == ()
    segments = ended["car"]
    assert segments[0].start == 0 and segments[-1].end == len(noisy) - 1
    # lane keep, merge (entry), lane keep, merge (exit), lane keep
    policies = [s.policy for s in segments]
    merged = [p for i, p in enumerate(policies) if i == 0 or p != policies[i - 1]]
    assert merged == ["lane_keep", "merge", "lane_keep", "merge", "lane_keep"]


def test_a_car_that_vanishes_is_ended_in_every_stage() -> None:
    road = _road("paper")
    track = _route_track(road, 1, 3)
    stack = PredictionStack(road, 0.1)
    z = np.column_stack([track.x, track.y, track.heading])
    for k in range(40):
        stack.step(k * 0.1, ["car"], z[k : k + 1])
    assert stack.track_ids == ("car",)
    gone = 0
    for k in range(40, 60):  # no more measurements: dropped after max_missed (1 s)
        f = stack.step(k * 0.1, [], np.zeros((0, 3)))
        if "car" in f.ended:
            gone = k
            assert len(f.ended["car"]) >= 1
    assert gone and stack.track_ids == ()
    assert stack.champ is not None and "car" not in stack.champ.track_ids


def test_forecasts_use_the_context() -> None:
    """A ring car's exit prior follows its entry arm: no U-turn back to where it came from."""
    road = _road("paper")
    track = _route_track(road, 0, 3)
    stack = PredictionStack(road, 0.1, filtered=False)
    last = None
    for step in stack.frames(track):
        f = step.frame
        lane = list(road.lanes.values())[int(f.lane[0])]
        if lane.kind == "ring" and int(f.exits_passed[0]) == 2:
            last = f  # on the ring before arm 3's exit, having passed arms 1 and 2
    assert last is not None
    hyps = stack.forecast(last)[0]
    names = {h.name: h.probability for h in hyps}
    # from arm 0, past 2 exits, the next exit (arm 3) is the only one left but a U-turn
    assert names.get("exit 3", 0.0) == pytest.approx(1.0)


def test_bad_use_is_a_clear_error() -> None:
    road = _road("paper")
    with pytest.raises(StackError, match="dt"):
        PredictionStack(road, 0.0)
    clean = PredictionStack(road, 0.1, filtered=False)
    with pytest.raises(StackError, match="observe"):
        clean.step(0.0, ["a"], np.zeros((1, 3)))
    with pytest.raises(StackError, match="2 ids but 1 states"):
        clean.observe(0.0, ["a", "b"], np.zeros((1, 5)))
    with pytest.raises(StackError, match="no frame"):
        clean.forecast()
    with pytest.raises(StackError, match="step"):
        PredictionStack(road, 0.1).observe(0.0, ["a"], np.zeros((1, 5)))
    with pytest.raises(StackError, match="road map"):
        PredictionStack(None, 0.1).forecast()
    track = _route_track(road, 0, 2)
    with pytest.raises(StackError, match="time step"):
        list(PredictionStack(road, 0.2).frames(track))
    assert math.isfinite(track.time_step())


def test_reset_forgets_every_car_and_gives_a_fresh_stacks_answers(reference: dict) -> None:
    ref = reference
    tracks = _measurements(ref, "paper")
    used = PredictionStack(_road("paper"), 0.1)
    for _ in used.frames(tracks):
        pass
    used.step(float(tracks.time.max()) + 0.1, ["someone"], np.array([[0.0, 0.0, 0.0]]))
    used.reset()
    assert used.track_ids == () and used.frame is None
    fresh = PredictionStack(_road("paper"), 0.1)
    for a, b in zip(used.frames(tracks), fresh.frames(tracks), strict=True):
        assert a.frame.ids == b.frame.ids
        np.testing.assert_array_equal(a.frame.x, b.frame.x)
        np.testing.assert_array_equal(a.frame.posterior, b.frame.posterior)
        np.testing.assert_array_equal(a.frame.exits_passed, b.frame.exits_passed)


# ------------------------------------ exits passed on rings with junctions without exit
ODD_RINGS = {
    # ring nodes of no arm between east and north, and between west and south
    "extra-nodes": RoundaboutSpec("extra-nodes", "test", radius=25.0,
                                  arm_angles=(0.0, 90.0, 180.0, 270.0),
                                  ring_nodes=(45.0, 225.0), approach_length=40.0),
    # north (arm 3) entry only, south (arm 1) exit only
    "one-way-arms": RoundaboutSpec("one-way-arms", "test", radius=25.0,
                                   arm_angles=(0.0, 90.0, 180.0, 270.0),
                                   arm_kinds=("both", "entry", "both", "exit"),
                                   approach_length=40.0),
}  # fmt: skip


@pytest.fixture(scope="module")
def odd_rings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, RoadMap]:
    return {
        name: load_sumo_net(build_net(spec, tmp_path_factory.mktemp(name)))
        for name, spec in ODD_RINGS.items()
    }


def _exits_between(road: RoadMap, entry: int, exit_: int) -> int:
    """Arms with an exit strictly between ``entry`` and ``exit_``, counter-clockwise."""
    n = len(road.arms)
    return sum(bool(road.arms[(entry + j) % n].exit_edges) for j in range(1, (exit_ - entry) % n))


@pytest.mark.parametrize("name", list(ODD_RINGS))
def test_context_counts_only_ring_junctions_with_an_exit(
    odd_rings: dict[str, RoadMap], name: str
) -> None:
    """A ring node of no arm, or of an entry-only arm, is driven through but no exit passed.

    Neither is the entry junction nor the exit taken: on every route the count ends at the
    number of arms with an exit strictly between entry and exit.
    """
    from predictor.exit_intent import exits_passed_on

    road = odd_rings[name]
    assert {a.index for a in road.arms if not a.exit_edges} == (
        {3} if name == "one-way-arms" else set()
    )
    no_exit_nodes = {lane.node for lane in road.lanes.values() if lane.kind == "ring_connection"
                     and road.exit_arm_of_lane(lane.id) is None}  # fmt: skip
    assert len(no_exit_nodes) == (2 if name == "extra-nodes" else 1)
    crossed = set()
    for entry, exit_ in sorted(road.od_routes()):
        track = _route_track(road, entry, exit_)
        crossed |= {road.lane(str(v)).node for v in track.lane_id} & no_exit_nodes
        want = _exits_between(road, entry, exit_)
        assert exits_passed_on(road, [str(v) for v in track.lane_id]) == want
        stack = PredictionStack(road, 0.1, filtered=False)
        passed = [int(step.frame.exits_passed[0]) for step in stack.frames(track)]
        assert passed[-1] == want, (entry, exit_, passed[-1])
        assert passed[0] == 0 and np.all(np.diff(passed) >= 0)
    assert crossed == no_exit_nodes  # the routes do drive through them


def test_exit_samples_skip_junctions_without_an_exit_and_count_only_real_destinations(
    odd_rings: dict[str, RoadMap],
) -> None:
    """From east (arm 2) to south (arm 1): past north (entry only), then west, then south."""
    from predictor.exit_intent import exit_samples

    road = odd_rings["one-way-arms"]
    track = _route_track(road, 2, 1)
    state = np.column_stack([track.x, track.y, track.heading, track.speed, np.zeros(len(track))])
    samples = exit_samples(track, road, state)
    assert [(s.arm, s.left) for s in samples] == [(0, False), (1, True)]
    # from east the car can leave by west or south: 1/2 at west, then certain at south
    assert [s.prior for s in samples] == pytest.approx([0.5, 1.0])


def test_forecast_exit_prior_counts_only_arms_with_an_exit(odd_rings: dict[str, RoadMap]) -> None:
    """West 0 and east 2 both ways, south 1 exit only, north 3 entry only.

    Going round from the east, a car can leave at west or south: at the west exit with no
    exit passed, 1/2 (not the 1/3 of four arms); at south after west, 1 (its last exit).
    From the north (no exit there to leave out) it can leave at any of the three exits:
    1/3 at the west, 1/2 at the south.
    """
    from predictor.forecast import CarContext, Forecaster

    road = odd_rings["one-way-arms"]
    r = road.ring_lane_radii[0]
    fc = Forecaster(road)
    cov = np.diag([0.04, 0.04, 0.003, 0.1, 0.003])
    cases = [
        # (angle round the centre, entry arm, exits passed, the next exit, P(leave there))
        (math.radians(150.0), 2, 0, 0, 1 / 2),
        (math.radians(-120.0), 2, 1, 1, 1.0),
        (math.radians(150.0), 3, 0, 0, 1 / 3),
        (math.radians(-120.0), 3, 1, 1, 1 / 2),
    ]
    for angle, entry, passed, nxt, p_leave in cases:
        xy = road.centre + r * np.array([math.cos(angle), math.sin(angle)])
        state = np.array([[xy[0], xy[1], angle + math.pi / 2, 7.0, 7.0 / r]])
        (hyps,) = fc.forecast(state, cov[None], [CarContext(entry, passed)])
        got = {h.name: h.probability for h in hyps}
        want = {f"exit {nxt}": p_leave, "stay": 1.0 - p_leave}
        assert got == pytest.approx({k: v for k, v in want.items() if v > 0}), (entry, passed)


# ------------------------------------------------ rows the tracker cannot give an estimate
GAP_PATTERNS = {
    # the car's row times in steps of 0.1 s -> the first row without an estimate (-1: none)
    "no gap": (list(range(30)), -1),
    "a gap in the first 8 rows": ([0, 1, 2, 5, 6, 7, 8, 9, 10, 11, 12, 13], 0),
    "a short gap once started": ([*range(10), *range(15, 30)], -1),
    "8 rows, a gap, then 3 rows": ([*range(8), 12, 13, 14], -1),
    "dropped after 1.1 s, restarts cleanly": ([*range(10), *range(21, 35)], -1),
    "dropped, restarts with a gap": ([*range(10), 21, 22, 23, 25, *range(26, 40)], 10),
    "1.0 s unmeasured keeps it": ([*range(10), 20, 21], -1),
    "too short to start at all": ([0, 1, 2, 3, 4], 0),
}


def _tracker_estimated(ticks: list[int]) -> list[bool]:
    """Which rows the real tracker estimates: run it tick by tick on a straight car."""
    from predictor.tracker import Tracker

    tracker = Tracker(dt=0.1)
    seen: set[int] = set()
    for k in range(ticks[0], ticks[-1] + 1):
        measured = k in ticks
        z = np.array([[8.0 * 0.1 * k, 0.0, 0.0]]) if measured else np.zeros((0, 3))
        est = tracker.step(0.1 * k, ["car"] if measured else [], z)
        if "car" in est.ids and measured:
            seen.add(k)
        if "car" in tracker.backfill:
            seen |= {round(t / 0.1) for t in tracker.backfill.pop("car")[0]}
    return [k in seen for k in ticks]


@pytest.mark.parametrize("name", list(GAP_PATTERNS))
def test_rows_without_an_estimate_are_found_before_any_work(name: str) -> None:
    """The check frames() makes up front agrees with what the tracker really does."""
    from predictor.stack import _first_unestimated

    ticks, want = GAP_PATTERNS[name]
    estimated = _tracker_estimated(ticks)
    assert (estimated.index(False) if not all(estimated) else -1) == want  # the tracker
    assert _first_unestimated(np.array(ticks, dtype=np.int64), 8, 11) == want  # the check
    n = len(ticks)
    x = 0.8 * np.array(ticks, dtype=float)
    tracks = Tracks(track_id=np.full(n, "car"), time=0.1 * np.array(ticks), x=x, y=np.zeros(n),
                    heading=np.zeros(n))  # fmt: skip
    frames = PredictionStack(None, 0.1).frames(tracks, every_row=True)
    if want < 0:
        assert sum(1 for _ in frames) == ticks[-1] - ticks[0] + 1
    else:
        t = 0.1 * ticks[want]
        with pytest.raises(StackError, match=rf"track 'car' has a gap .* row at t={t:g} s"):
            next(iter(frames))
    # without every_row such a row just has no estimate
    assert sum(1 for _ in PredictionStack(None, 0.1).frames(tracks)) == ticks[-1] - ticks[0] + 1


def test_clean_tracks_without_speed_or_yaw_rate_get_them_causally() -> None:
    """A car on a circle of 20 m at 0.4 rad/s, 10 Hz, columns left out: derived by hand.

    Speed: the chord per step, 2 R sin(w dt / 2) / dt, the first row taking the second's.
    Yaw rate: the heading's backward difference over the last 0.1 s (1 row), 0 on the
    first row; across a gap divided by the time it spans.
    With a yaw acceleration ``alpha`` that difference is omega + alpha (t_k + t_j) / 2,
    t_j the time of the row it reaches back to.
    """
    from predictor.stack import YAW_RATE_WINDOW, _table_states

    radius, omega, dt = 20.0, 0.4, 0.1
    t = np.concatenate([np.arange(30) * dt, 3.5 + np.arange(10) * dt])  # a 0.6 s gap
    alpha = 0.05
    turning = Tracks(np.array(["c"] * len(t)), t, np.zeros(len(t)), np.zeros(len(t)),
                     np.angle(np.exp(1j * (omega * t + 0.5 * alpha * t**2))))  # fmt: skip
    back = np.maximum(np.arange(len(t)) - 1, 0)  # the row before, across the gap too
    want = omega + alpha * (t + t[back]) / 2
    np.testing.assert_allclose(_table_states(turning)[1:, 4], want[1:], rtol=1e-9)
    a = omega * t
    tracks = Tracks(np.array(["c"] * len(t)), t, radius * np.cos(a), radius * np.sin(a),
                    np.angle(np.exp(1j * (a + math.pi / 2))))  # fmt: skip
    states = _table_states(tracks)
    assert YAW_RATE_WINDOW == pytest.approx(0.1)
    chord = 2 * radius * math.sin(omega * dt / 2) / dt
    np.testing.assert_allclose(states[1:30, 3], chord, rtol=1e-9)
    assert states[0, 3] == pytest.approx(chord)
    assert states[0, 4] == 0.0
    np.testing.assert_allclose(states[1:, 4], omega, rtol=1e-9)  # gap rows included
    # a known yaw_rate or speed column is kept as it is
    given = tracks.replace(speed=np.full(len(t), 9.0), yaw_rate=np.full(len(t), -1.0))
    np.testing.assert_array_equal(_table_states(given)[:, 3:], [[9.0, -1.0]] * len(t))


def test_map_aid_can_be_switched_off_and_the_rest_keeps_the_map() -> None:
    """``map_aid=False``: the plain filter's estimates (as with no map), CHAMP still runs."""
    road = _road("paper")
    clean = _route_track(road, 0, 2)
    rng = np.random.default_rng(3)
    noisy = clean.replace(
        x=clean.x + rng.normal(0, 0.5, len(clean)), y=clean.y + rng.normal(0, 0.5, len(clean)),
        heading=clean.heading + rng.normal(0, 0.5, len(clean)), speed=None, lane_id=None,
    )  # fmt: skip

    def estimates(stack: PredictionStack) -> tuple[np.ndarray, list[int]]:
        xs, policies = [], []
        for step in stack.frames(noisy):
            if len(step.frame.ids):
                xs.append(step.frame.x[0])
                policies.append(int(step.frame.policy[0]))
        return np.array(xs), policies

    plain, _ = estimates(PredictionStack(None, 0.1))
    off, policies = estimates(PredictionStack(road, 0.1, map_aid=False))
    aided, _ = estimates(PredictionStack(road, 0.1))
    np.testing.assert_array_equal(off, plain)
    assert len(off) > 100 and POLICY_NAMES.index("merge") in policies  # CHAMP ran
    assert np.max(np.abs(aided[:, :2] - plain[:, :2])) > 0.05


@pytest.mark.parametrize(("dt", "rows"), [(0.04, 2), (0.05, 2), (0.1, 1), (0.02, 5)])
def test_yaw_rate_window_is_a_tenth_of_a_second_of_rows(dt: float, rows: int) -> None:
    """25 Hz (rounD): round(0.1 / 0.04) = 2 rows back (Python rounds 2.5 to even); 20 Hz: 2;
    10 Hz: 1; 50 Hz: 5. With a yaw acceleration alpha the backward difference over w rows
    is omega + alpha (t_k + t_{k-w}) / 2 (fewer rows at the start)."""
    from predictor.stack import _table_states

    omega, alpha = 0.4, 0.05
    t = np.arange(40) * dt
    tracks = Tracks(
        np.array(["c"] * len(t)),
        t,
        np.zeros(len(t)),
        np.zeros(len(t)),
        np.angle(np.exp(1j * (omega * t + 0.5 * alpha * t**2))),
    )
    back = np.maximum(np.arange(len(t)) - rows, 0)
    want = omega + alpha * (t + t[back]) / 2
    np.testing.assert_allclose(_table_states(tracks)[1:, 4], want[1:], rtol=1e-9)


def _noisy_paper():
    road = _road("paper")
    clean = _route_track(road, 0, 2)
    rng = np.random.default_rng(3)
    noisy = clean.replace(
        x=clean.x + rng.normal(0, 0.5, len(clean)),
        y=clean.y + rng.normal(0, 0.5, len(clean)),
        heading=clean.heading + rng.normal(0, 0.5, len(clean)),
        speed=None,
        lane_id=None,
    )
    return road, noisy


def test_segment_tracks_passes_map_aid_to_the_tracker() -> None:
    """segment_tracks(source="causal", map_aid=False) = the stack's map_aid=False answers."""
    from predictor.policies import ESTIMATE_RESIDUALS
    from predictor.segmentation import segment_tracks
    from predictor.stack import PredictionStack

    road, noisy = _noisy_paper()
    off = segment_tracks(noisy, road, source="causal", online=True, map_aid=False)
    on = segment_tracks(noisy, road, source="causal", online=True)
    stack = PredictionStack(road, 0.1, policy_params=ESTIMATE_RESIDUALS, map_aid=False)
    want = np.zeros(len(noisy))
    for step in stack.frames(noisy, every_row=True):
        have = step.car_rows >= 0
        want[step.car_rows[have]] = step.frame.posterior[have]
        for tid, b in step.frame.births.items():
            rows = step.birth_rows[tid]
            want[rows[rows >= 0]] = b.posterior[rows >= 0]
    np.testing.assert_array_equal(off.extra["online_probability"], want)
    assert not np.array_equal(on.extra["online_probability"], want)


def test_forecasts_react_to_traffic_that_is_not_forecast() -> None:
    """The ego passed as ``traffic`` (stopped ahead) stops the car behind it."""
    from predictor.forecast import CarContext

    from .test_champ import _map
    from .test_forecast import _point_on

    road = _map()
    stack = PredictionStack(road, 0.1, filtered=False, segment=False)
    car_xy, h = _point_on(road, "a0_in_0", 25.0)
    ego_xy, _ = _point_on(road, "a0_in_0", 5.0)
    frame = stack.observe(0.0, ["car"], np.array([[car_xy[0], car_xy[1], h, 8.0, 0.0]]))
    ego = (np.array([[ego_xy[0], ego_xy[1], h, 0.0, 0.0]]), [CarContext(exit_arm=2)])
    (alone,) = stack.forecast(frame)
    (behind,) = stack.forecast(frame, traffic=ego)
    assert np.hypot(*(alone[0].mean[-1] - car_xy)) > 20.0  # 8 m/s for 3 s, through
    assert np.hypot(*(behind[0].mean[-1] - car_xy)) < 20.0 - 5.0  # behind the ego's rear
    with pytest.raises(StackError, match="traffic"):
        stack.forecast(frame, traffic=(ego[0], []))


def test_lengths_given_to_the_stack_reach_the_forecasts() -> None:
    from .test_champ import _map
    from .test_forecast import _point_on

    road = _map()
    stack = PredictionStack(road, 0.1, filtered=False, segment=False)
    a, h = _point_on(road, "a0_in_0", 5.0)
    b, _ = _point_on(road, "a0_in_0", 30.0)
    x = np.array([[a[0], a[1], h, 0.0, 0.0], [b[0], b[1], h, 6.0, 0.0]])
    frame = stack.observe(0.0, ["bus", "car"], x, lengths=np.array([12.0, np.nan]))
    assert frame.length is not None and frame.length[0] == 12.0 and np.isnan(frame.length[1])
    assert [c.length for c in frame.contexts()] == [12.0, None]
    # kept while later frames do not say
    assert stack.observe(0.1, ["bus", "car"], x).length[0] == 12.0  # type: ignore[index]
    with pytest.raises(StackError, match="lengths"):
        stack.observe(0.2, ["bus", "car"], x, lengths=np.array([12.0]))
    with pytest.raises(StackError, match="> 0 m"):
        stack.observe(0.2, ["bus", "car"], x, lengths=np.array([12.0, -1.0]))
    plain = PredictionStack(road, 0.1, filtered=False, segment=False)
    assert plain.observe(0.0, ["bus", "car"], x).length is None
