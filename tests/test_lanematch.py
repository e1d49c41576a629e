import glob
import math

import numpy as np
import pytest

from predictor.lanematch import LaneMatcher
from predictor.roadmap import RoadMap, load_sumo_net

NETS = sorted(glob.glob("roundabout_env/scenarios/*/*.net.xml"))


@pytest.fixture(scope="module", params=NETS, ids=lambda p: p.split("/")[-2])
def road(request: pytest.FixtureRequest) -> RoadMap:
    return load_sumo_net(request.param)


def _points(road: RoadMap, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random points around the map, half of them on or near the centrelines."""
    shapes = np.vstack([lane.shape for lane in road.lanes.values()])
    lo, hi = shapes.min(axis=0) - 10.0, shapes.max(axis=0) + 10.0
    free = rng.uniform(lo, hi, size=(n // 2, 2))
    near = shapes[rng.integers(0, len(shapes), n - n // 2)]
    near = near + rng.normal(0.0, 1.5, near.shape) * rng.integers(0, 2, (len(near), 1))
    xy = np.vstack([free, near])
    heading = rng.uniform(-3 * math.pi, 3 * math.pi, n)  # also unwrapped headings
    return xy, heading


@pytest.mark.parametrize("max_angle", [1.0, 0.3, 0.05, math.pi])
def test_match_is_nearest_lane_bit_for_bit(road: RoadMap, max_angle: float) -> None:
    rng = np.random.default_rng(round(max_angle * 100))
    xy, heading = _points(road, 3000, rng)
    # exact vertices and the lanes' own directions: ties between segments and exact angles
    verts = np.vstack([lane.shape for lane in road.lanes.values()])
    xy = np.vstack([xy, verts])
    heading = np.concatenate([heading, rng.uniform(-math.pi, math.pi, len(verts))])
    matcher = LaneMatcher(road)
    assert matcher.lane_ids == tuple(road.lanes)
    lane, lateral, along = matcher.match(xy, heading, max_angle)
    ids, lat_ref, along_ref = road.nearest_lane(xy, heading, max_angle)
    assert lane.dtype == np.intp
    assert [matcher.lane_ids[i] for i in lane] == ids
    np.testing.assert_array_equal(lateral, lat_ref)
    np.testing.assert_array_equal(along, along_ref)


def test_no_segment_within_the_angle_falls_back_to_the_nearest(road: RoadMap) -> None:
    matcher = LaneMatcher(road)
    lane = next(iter(road.lanes.values()))
    xy = lane.shape[:1] + 0.1
    d = lane.shape[1] - lane.shape[0]
    backwards = math.atan2(d[1], d[0]) + math.pi
    idx, _, _ = matcher.match(xy, np.array([backwards]), 1e-9)
    ids, _, _ = road.nearest_lane(xy, np.array([backwards]), 1e-9)
    assert matcher.lane_ids[idx[0]] == ids[0]


def test_shapes_and_empty_input(road: RoadMap) -> None:
    matcher = LaneMatcher(road)
    lane, lateral, along = matcher.match(np.zeros((0, 2)), np.zeros(0), 1.0)
    assert lane.shape == lateral.shape == along.shape == (0,)
    with pytest.raises(ValueError, match="heading"):
        matcher.match(np.zeros((3, 2)), np.zeros(2), 1.0)
