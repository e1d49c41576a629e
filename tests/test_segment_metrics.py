"""predictor.segment_metrics on tiny label sequences scored by hand."""

import pytest

from predictor.segment_metrics import SegmentScore, _iou, runs


def labels(s: str) -> list[str]:
    """'M' is a merge sample, anything else lane keeping."""
    return ["merge" if ch == "M" else "lane_keep" for ch in s]


def test_runs_are_first_and_last_sample_inclusive() -> None:
    #                    0123456789
    assert runs(labels(".MM..M...M")) == [(1, 2), (5, 5), (9, 9)]
    assert runs(labels("MMM.")) == [(0, 2)]
    assert runs(labels("MMM")) == [(0, 2)]  # a run reaching the end
    assert runs(labels("....")) == []
    assert runs([]) == []
    assert runs(["a", "b", "b", "a"], policy="b") == [(1, 2)]


def test_iou_counts_samples_inclusively() -> None:
    # (0, 3) and (2, 5): intersection 2..3 = 2 samples, union 0..5 = 6 -> 1/3
    assert _iou((0, 3), (2, 5)) == pytest.approx(1 / 3)
    # (0, 3) and (1, 3): 3 of 4
    assert _iou((0, 3), (1, 3)) == pytest.approx(0.75)
    # (0, 3) and (2, 3): 2 of 4, exactly the threshold
    assert _iou((0, 3), (2, 3)) == pytest.approx(0.5)
    # one sample each, the same sample: 1
    assert _iou((4, 4), (4, 4)) == 1.0
    # disjoint: 0, not negative
    assert _iou((0, 1), (3, 4)) == 0.0
    assert _iou((0, 1), (2, 2)) == 0.0  # adjacent


#        index 01234567890123456789
TRUTH = labels("..MMMM....MM...MM...")  # true runs A (2, 5), B (10, 11), C (15, 16)
FOUND = labels("...MMMM....MMM.MM.MM")  # found (3, 6), (11, 13), (15, 16), (18, 19)
ONLINE = labels("....MM.......M......")  # online merge at 4, 5 and 13


def test_segment_score_by_hand() -> None:
    sc = SegmentScore()
    sc.add(TRUTH, FOUND, ONLINE, dt=0.5)
    # A (2, 5) ~ (3, 6): intersection 3..5 = 3, union 2..6 = 5: IoU 0.6, matched
    # B (10, 11) ~ (11, 13): intersection 1, union 10..13 = 4: IoU 0.25, not matched
    # C (15, 16) ~ (15, 16): IoU 1, matched; (18, 19) overlaps nothing
    assert (sc.true_segments, sc.found_segments, sc.matched) == (3, 4, 2)
    assert sc.precision == pytest.approx(2 / 4)
    assert sc.recall == pytest.approx(2 / 3)
    # 2 p r / (p + r) = 2 (1/2)(2/3) / (1/2 + 2/3) = (2/3) / (7/6) = 4/7
    assert sc.f1 == pytest.approx(4 / 7)
    # A: start |3 - 2| * 0.5 = 0.5 s, end |6 - 5| * 0.5 = 0.5 s; C: 0 and 0
    assert sc.timing_errors == pytest.approx([0.5, 0.5, 0.0, 0.0])
    # truth and online differ at 2, 3 (A not yet seen), 10, 11 (B), 13, 15, 16 (C):
    # 7 of 20 samples, so 13 agree
    assert (sc.online_agree, sc.online_rows) == (13, 20)
    # A recognised at 4: (4 - 2) * 0.5 = 1.0 s; B at 13 (within 2 s = 4 samples after its
    # last sample 11): (13 - 10) * 0.5 = 1.5 s; C never (no online merge from 15 on)
    assert sc.delays == pytest.approx([1.0, 1.5])
    assert sc.missed_online == 1
    assert sc.summary() == (
        "merge segments: F1 0.571 (precision 0.500, recall 0.667; 2/3 true, 4 found); "
        "change-point timing error median 0.25 s; online agreement 0.650; "
        "merge recognised online after 1.25 s on average (1 not by 2 s after the merge)"
    )


def test_scores_add_up_over_tracks() -> None:
    sc = SegmentScore()
    sc.add(TRUTH, FOUND, ONLINE, dt=0.5)
    # a second track, dt 0.1: true (1, 4), found (1, 4): matched, timing errors 0 and 0;
    # online merge first at 3: (3 - 1) * 0.1 = 0.2 s; online == truth at 0, 3 and 4
    sc.add(labels(".MMMM."), labels(".MMMM."), labels("...MMM"), dt=0.1)
    assert (sc.true_segments, sc.found_segments, sc.matched) == (4, 5, 3)
    assert sc.precision == pytest.approx(3 / 5)
    assert sc.recall == pytest.approx(3 / 4)
    assert sc.timing_errors == pytest.approx([0.5, 0.5, 0.0, 0.0, 0.0, 0.0])
    assert (sc.online_agree, sc.online_rows) == (13 + 3, 26)
    assert sc.delays == pytest.approx([1.0, 1.5, 0.2])
    assert sc.missed_online == 1


def test_a_found_segment_matches_one_true_segment_only() -> None:
    sc = SegmentScore()
    # true (0, 1) and (3, 4); found (0, 4) overlaps each by 2 of 5 samples: IoU 0.4 < 0.5
    sc.add(labels("MM.MM"), labels("MMMMM"), labels("....."), dt=1.0)
    assert sc.matched == 0
    sc = SegmentScore()
    # true (0, 1) and (3, 3); found (0, 3): IoU 2/4 = 0.5 with the first (matched) and 1/4
    # with the second. (With the 0.5 threshold one found run can never reach it with two
    # true runs: they would need half of it each, but it also covers the gap between them.)
    sc.add(labels("MM.M"), labels("MMMM"), labels("...."), dt=1.0)
    assert (sc.true_segments, sc.found_segments, sc.matched) == (2, 1, 1)
    assert sc.timing_errors == pytest.approx([0.0, 2.0])  # |0 - 0|, |3 - 1|
    assert sc.precision == 1.0 and sc.recall == 0.5
    assert (sc.delays, sc.missed_online) == ([], 2)


def test_iou_of_exactly_one_half_matches() -> None:
    sc = SegmentScore()
    # true (0, 3), found (2, 3): IoU 2/4 = 0.5 -> matched (the threshold is inclusive)
    sc.add(labels("MMMM"), labels("..MM"), labels("MMMM"), dt=1.0)
    assert sc.matched == 1
    assert sc.timing_errors == pytest.approx([2.0, 0.0])
    assert sc.delays == [0.0]  # recognised at its first sample


def test_online_window_ends_two_seconds_after_the_true_segment() -> None:
    # dt 0.5: the window is the true run and round(2 / 0.5) = 4 samples after its last one
    #           0123456789
    truth = labels("MM........")  # (0, 1): the window is samples 0..5
    sc = SegmentScore()
    sc.add(truth, truth, labels(".....M...."), dt=0.5)  # at 5: the window's last sample
    assert sc.delays == [2.5] and sc.missed_online == 0
    sc = SegmentScore()
    sc.add(truth, truth, labels("......M..."), dt=0.5)  # at 6: too late
    assert sc.delays == [] and sc.missed_online == 1


def test_empty_scores() -> None:
    sc = SegmentScore()
    assert (sc.precision, sc.recall, sc.f1) == (0.0, 0.0, 0.0)
    sc.add(labels("...."), labels("...."), labels("...."), dt=0.1)
    assert (sc.true_segments, sc.found_segments, sc.online_agree) == (0, 0, 4)
    assert (sc.precision, sc.recall, sc.f1) == (0.0, 0.0, 0.0)
    text = sc.summary()
    assert "F1 0.000" in text and "median nan s" in text and "after nan s" in text
    assert "online agreement 1.000" in text
