"""Tests of predictor.tracks: CSV reading/writing, validation, atomic output, noise."""

from __future__ import annotations

import math
import os
import pickle
import stat
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from predictor import tracks as tracks_mod
from predictor.tracks import (
    OutputPathError,
    TrackFileError,
    Tracks,
    atomic_output,
    atomic_write_text,
    check_writable,
    noisify,
    read_tracks,
    wrap_angle,
    write_tracks,
)

HEADER = "track_id,time,x,y,heading\n"


def make_tracks(n_per_track: int = 5, ids: tuple[str, ...] = ("a", "b"), dt: float = 0.1) -> Tracks:
    n = n_per_track * len(ids)
    rng = np.random.default_rng(0)
    return Tracks(
        track_id=np.repeat(np.array(ids), n_per_track),
        time=np.tile(np.arange(n_per_track) * dt, len(ids)),
        x=rng.uniform(-50, 50, n),
        y=rng.uniform(-50, 50, n),
        heading=rng.uniform(-np.pi, np.pi, n),
        speed=rng.uniform(0, 15, n),
        yaw_rate=rng.uniform(-0.5, 0.5, n),
        lane_id=np.array(["e1_0"] * n),
        policy=np.array(["lane_keep", "merge"] * (n // 2) + ["merge"] * (n % 2)),
        extra={"std_x": rng.uniform(0, 1, n), "note": np.array(['a, quoted "one"'] * n)},
    )


def write(tmp_path: Path, text: str, name: str = "tracks.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- round trip


def test_round_trip_all_columns(tmp_path: Path) -> None:
    original = make_tracks()
    path = tmp_path / "out.csv"
    write_tracks(original, path)
    back = read_tracks(path)

    assert back.columns() == original.columns()
    assert back.columns() == [
        "track_id",
        "time",
        "x",
        "y",
        "heading",
        "speed",
        "yaw_rate",
        "lane_id",
        "policy",
        "std_x",
        "note",
    ]
    assert len(back) == len(original)
    np.testing.assert_array_equal(back.track_id, original.track_id)
    np.testing.assert_allclose(back.time, original.time, atol=5e-7)
    np.testing.assert_allclose(back.x, original.x, atol=5e-5)
    np.testing.assert_allclose(back.y, original.y, atol=5e-5)
    np.testing.assert_allclose(back.heading, original.heading, atol=5e-7)
    assert back.speed is not None and original.speed is not None
    np.testing.assert_allclose(back.speed, original.speed, atol=5e-5)
    assert back.yaw_rate is not None and original.yaw_rate is not None
    np.testing.assert_allclose(back.yaw_rate, original.yaw_rate, atol=5e-7)
    assert back.lane_id is not None and back.policy is not None
    np.testing.assert_array_equal(back.lane_id, original.lane_id)
    np.testing.assert_array_equal(back.policy, np.asarray(original.policy))
    np.testing.assert_allclose(back.extra["std_x"], original.extra["std_x"], atol=5e-7)
    assert back.extra["std_x"].dtype == np.float64
    np.testing.assert_array_equal(back.extra["note"], original.extra["note"])
    assert back.time_step() == pytest.approx(0.1, rel=1e-9)


def test_round_trip_required_only(tmp_path: Path) -> None:
    t = Tracks(track_id=["7", "7"], time=[0.0, 0.5], x=[1.0, 2.0], y=[3.0, 4.0], heading=[0, 1])
    write_tracks(t, tmp_path / "o.csv")
    assert (tmp_path / "o.csv").read_text() == (
        "track_id,time,x,y,heading\n7,0.000000,1.0000,3.0000,0.000000\n"
        "7,0.500000,2.0000,4.0000,1.000000\n"
    )
    back = read_tracks(tmp_path / "o.csv")
    assert back.speed is None and back.policy is None and back.extra == {}
    assert back.track_ids() == ["7"]


def test_round_trip_30_hz_stays_uniform(tmp_path: Path) -> None:
    # 1/30 s is not a decimal; the written times must still read back as uniform,
    # including a gap of 29 missing steps.
    steps = np.r_[np.arange(60), np.arange(90, 120)]
    t = Tracks(
        track_id=["v"] * steps.size,
        time=1000.0 + steps / 30.0,
        x=np.zeros(steps.size),
        y=np.zeros(steps.size),
        heading=np.zeros(steps.size),
    )
    write_tracks(t, tmp_path / "o.csv")
    assert read_tracks(tmp_path / "o.csv").time_step() == pytest.approx(1 / 30, rel=1e-5)


def test_output_is_byte_identical(tmp_path: Path) -> None:
    write_tracks(make_tracks(), tmp_path / "one.csv")
    write_tracks(make_tracks(), tmp_path / "two.csv")
    one = (tmp_path / "one.csv").read_bytes()
    assert one == (tmp_path / "two.csv").read_bytes()
    # Reading and writing again changes nothing either.
    write_tracks(read_tracks(tmp_path / "one.csv"), tmp_path / "three.csv")
    assert (tmp_path / "three.csv").read_bytes() == one
    assert b"\r" not in one


def test_float_format_override(tmp_path: Path) -> None:
    t = make_tracks(n_per_track=2)
    write_tracks(t, tmp_path / "o.csv", float_format={"x": "%.1f"})
    line = (tmp_path / "o.csv").read_text().splitlines()[1].split(",")
    assert line[2] == f"{t.x[0]:.1f}"
    with pytest.raises(ValueError, match="not a float column"):
        write_tracks(t, tmp_path / "p.csv", float_format={"policy": "%.1f"})
    with pytest.raises(ValueError, match="not a float format"):
        write_tracks(t, tmp_path / "p.csv", float_format={"x": "%s %s"})
    assert not (tmp_path / "p.csv").exists()


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(min_value=-1e5, max_value=1e5, allow_nan=False), min_size=1, max_size=20))
def test_round_trip_property(tmp_path_factory: pytest.TempPathFactory, xs: list[float]) -> None:
    n = len(xs)
    t = Tracks(
        track_id=["a"] * n,
        time=np.arange(n) * 0.1,
        x=np.array(xs),
        y=-np.array(xs),
        heading=wrap_angle(np.array(xs)),
    )
    path = tmp_path_factory.mktemp("rt") / "t.csv"
    write_tracks(t, path)
    back = read_tracks(path)
    np.testing.assert_allclose(back.x, t.x, rtol=0, atol=5.001e-5)
    np.testing.assert_allclose(back.y, t.y, rtol=0, atol=5.001e-5)
    np.testing.assert_allclose(back.heading, t.heading, rtol=0, atol=5.001e-7)


def test_write_refuses_non_finite(tmp_path: Path) -> None:
    t = make_tracks(n_per_track=2)
    bad = t.replace(x=np.array([0.0, np.nan, 1.0, 2.0]))
    with pytest.raises(ValueError, match=r"column 'x': row 1 is nan"):
        write_tracks(bad, tmp_path / "o.csv")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- reading


def test_error_message_format(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    rows = [f"a,{i / 10:.1f},{i},0,0\n" for i in range(10)] + ["a,1.0,abc,0,0\n"]
    Path("tracks.csv").write_text(HEADER + "".join(rows))
    with pytest.raises(TrackFileError) as info:
        read_tracks("tracks.csv")
    assert str(info.value) == "tracks.csv: line 12, column 'x': not a number: 'abc'"
    assert (info.value.path, info.value.row, info.value.column) == ("tracks.csv", 12, "x")
    assert "\n" not in str(info.value)


GOOD = "a,0.0,0,0,0\na,0.1,1,0,0\n"

BAD_FILES = [
    # text, line, column, message fragment
    pytest.param(
        "track_id,time,x,y\na,0,0,0\n",
        1,
        None,
        "missing required column(s) 'heading'; found: 'track_id', 'time', 'x', 'y'",
        id="missing column",
    ),
    pytest.param(
        "track_id,time,x,y,heading,x\na,0,0,0,0,0\n",
        1,
        "x",
        "duplicate column",
        id="duplicate column",
    ),
    pytest.param(
        "track_id,time,x,y,heading,\na,0,0,0,0,0\n",
        1,
        None,
        "empty column name",
        id="empty column name",
    ),
    pytest.param(HEADER + GOOD + "a,0.2,abc,0,0\n", 4, "x", "not a number: 'abc'", id="bad number"),
    pytest.param(HEADER + GOOD + "a,0.2,,0,0\n", 4, "x", "empty value", id="empty number"),
    pytest.param(HEADER + GOOD + "a,0.2,0,nan,0\n", 4, "y", "not a finite number: 'nan'", id="nan"),
    pytest.param(HEADER + "a,0.0,0,0,inf\n", 2, "heading", "not a finite number: 'inf'", id="inf"),
    pytest.param(
        "track_id,time,x,y,heading,speed\na,0,0,0,0,-inf\n",
        2,
        "speed",
        "not a finite number",
        id="minus inf speed",
    ),
    pytest.param(
        "track_id,time,x,y,heading,std_x\na,0,0,0,0,NaN\n",
        2,
        "std_x",
        "not a finite number",
        id="nan std",
    ),
    pytest.param(
        "track_id,time,x,y,heading,yaw_rate\na,0,0,0,0,fast\n",
        2,
        "yaw_rate",
        "not a number",
        id="bad yaw_rate",
    ),
    pytest.param(
        "track_id,time,x,y,heading,policy\na,0,0,0,0,merge\na,0.1,0,0,0,overtake\n",
        3,
        "policy",
        "unknown policy 'overtake'",
        id="unknown policy",
    ),
    pytest.param(
        "track_id,time,x,y,heading,policy\na,0,0,0,0,\n",
        2,
        "policy",
        "unknown policy ''",
        id="empty policy",
    ),
    pytest.param(
        HEADER + "a,0.0,0,0,0\na,0.2,0,0,0\na,0.1,0,0,0\n",
        4,
        "time",
        "time not increasing in track 'a': 0.1 s after 0.2 s (line 3)",
        id="unsorted time",
    ),
    pytest.param(
        HEADER + "a,0.0,0,0,0\nb,0.0,0,0,0\na,0.0,0,0,0\n",
        4,
        "time",
        "time not increasing",
        id="repeated time",
    ),
    pytest.param(
        HEADER + "a,0.0,0,0,0\na,0.1,0,0,0\na,0.2,0,0,0\na,0.35,0,0,0\n",
        5,
        "time",
        "non-uniform time step in track 'a'",
        id="non-uniform step",
    ),
    pytest.param(
        HEADER + "a,0.0,0,0,0\na,0.1,0,0,0\na,0.25,0,0,0\na,0.35,0,0,0\n",
        4,
        "time",
        "non-uniform time step",
        id="non-uniform step in gap",
    ),
    pytest.param(
        HEADER + "a,0.0,0,0,0\nb,0.0,0,0,0\na,0.1,0,0,0\nb,0.25,0,0,0\na,0.2,0,0,0\nb,0.5,0,0,0\n",
        5,
        "time",
        "tracks have different time steps: 0.25 s in track 'b', 0.1 s in track 'a'",
        id="different steps",
    ),
    pytest.param(
        HEADER + GOOD + "a,0.2,0,0,0,9\n",
        4,
        None,
        "expected 5 fields as in the header, found 6",
        id="ragged row long",
    ),
    pytest.param(
        HEADER + GOOD + "a,0.2,0,0\n",
        4,
        None,
        "expected 5 fields as in the header, found 4",
        id="ragged row short",
    ),
    pytest.param(HEADER + ",0.0,0,0,0\n", 2, "track_id", "empty track_id", id="empty track id"),
    pytest.param("", None, None, "file is empty", id="empty file"),
    pytest.param("\n  \n\n", None, None, "file is empty", id="blank file"),
    pytest.param(HEADER + 'a,0.0,0,0,"0\n', 2, None, "malformed CSV", id="unterminated quote"),
]


@pytest.mark.parametrize(("text", "line", "column", "fragment"), BAD_FILES)
def test_validation_errors(
    tmp_path: Path, text: str, line: int | None, column: str | None, fragment: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(TrackFileError) as info:
        read_tracks(path)
    err = info.value
    assert err.row == line
    assert err.column == column
    assert fragment in err.reason
    message = str(err)
    assert message.startswith(str(path) + ": ")
    if line is not None:
        assert f"line {line}" in message
    if column is not None:
        assert f"column {column!r}" in message
    assert "\n" not in message
    assert isinstance(err, ValueError)


def test_line_numbers_count_blank_lines(tmp_path: Path) -> None:
    path = write(tmp_path, "\n" + HEADER + "\na,0.0,0,0,0\n\na,0.1,x,0,0\n")
    with pytest.raises(TrackFileError) as info:
        read_tracks(path)
    assert (info.value.row, info.value.column) == (6, "x")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(TrackFileError, match="file not found") as info:
        read_tracks(tmp_path / "nope.csv")
    assert info.value.row is None and info.value.column is None
    assert str(tmp_path / "nope.csv") in str(info.value)


def test_directory_is_not_a_file(tmp_path: Path) -> None:
    with pytest.raises(TrackFileError, match="is a directory"):
        read_tracks(tmp_path)


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    path.write_bytes(HEADER.encode() + b"\xff\xfe,0,0,0,0\n")
    with pytest.raises(TrackFileError, match="not UTF-8"):
        read_tracks(path)


def test_gap_of_whole_steps_is_accepted(tmp_path: Path) -> None:
    path = write(tmp_path, HEADER + "a,0.0,0,0,0\na,0.1,0,0,0\na,0.4,0,0,0\na,0.5,0,0,0\n")
    t = read_tracks(path)
    np.testing.assert_allclose(t.time, [0.0, 0.1, 0.4, 0.5])
    assert t.time_step() == pytest.approx(0.1, rel=1e-9)


def test_slower_track_on_the_same_clock_is_accepted(tmp_path: Path) -> None:
    # A track seen every other step is a track with gaps, not a different clock.
    path = write(tmp_path, HEADER + "a,0.0,0,0,0\na,0.1,0,0,0\nb,0.0,0,0,0\nb,0.2,0,0,0\n")
    assert read_tracks(path).time_step() == pytest.approx(0.1, rel=1e-9)


def test_interleaved_tracks_are_accepted(tmp_path: Path) -> None:
    text = HEADER + "".join(
        f"{tid},{i / 10:.1f},{i},{len(tid)},0\n" for i in range(4) for tid in ("car2", "car1", "c3")
    )
    t = read_tracks(write(tmp_path, text))
    assert len(t) == 12
    assert t.track_ids() == ["car2", "car1", "c3"]
    groups = t.groups()
    assert [g[0] for g in groups] == ["car2", "car1", "c3"]
    np.testing.assert_array_equal(groups[0][1], [0, 3, 6, 9])
    np.testing.assert_array_equal(groups[1][1], [1, 4, 7, 10])
    for tid, rows in groups:
        assert set(t.track_id[rows]) == {tid}
        assert np.all(np.diff(t.time[rows]) > 0)
    assert t.time_step() == pytest.approx(0.1, rel=1e-9)


def test_single_rows_header_only_bom_and_whitespace(tmp_path: Path) -> None:
    t = read_tracks(write(tmp_path, "\ufefftrack_id, time ,x,y,heading\na,5,1,2,3\nb,7,1,2,3\n"))
    assert t.track_ids() == ["a", "b"]
    np.testing.assert_array_equal(t.time, [5.0, 7.0])
    with pytest.raises(ValueError, match="no track has two rows"):
        t.time_step()
    empty = read_tracks(write(tmp_path, HEADER, "h.csv"))
    assert len(empty) == 0 and empty.groups() == [] and empty.track_ids() == []


def test_extra_columns_round_trip_unchanged(tmp_path: Path) -> None:
    text = "track_id,time,x,y,heading,changepoint,comment\na,0.0,0,0,0,1,x;y\na,0.1,0,0,0,0,\n"
    t = read_tracks(write(tmp_path, text))
    assert list(t.extra) == ["changepoint", "comment"]
    np.testing.assert_array_equal(t.extra["changepoint"], ["1", "0"])
    write_tracks(noisify(t, rng=np.random.default_rng(1)), tmp_path / "n.csv")
    lines = (tmp_path / "n.csv").read_text().splitlines()
    assert lines[0] == "track_id,time,x,y,heading,changepoint,comment"
    assert lines[1].endswith(",1,x;y") and lines[2].endswith(",0,")


def test_error_pickles_with_location() -> None:
    err = TrackFileError("f.csv", "bad", row=3, column="x")
    back = pickle.loads(pickle.dumps(err))
    assert (back.path, back.row, back.column, str(back)) == ("f.csv", 3, "x", str(err))


# --------------------------------------------------------------------------- Tracks


def test_tracks_validates_shapes_and_policy() -> None:
    with pytest.raises(ValueError, match="column 'x' has shape"):
        Tracks(track_id=["a", "a"], time=[0, 1], x=[0], y=[0, 0], heading=[0, 0])
    with pytest.raises(ValueError, match="unknown policy 'turn'"):
        Tracks(track_id=["a"], time=[0], x=[0], y=[0], heading=[0], policy=["turn"])
    with pytest.raises(ValueError, match="standard column"):
        Tracks(track_id=["a"], time=[0], x=[0], y=[0], heading=[0], extra={"speed": [1.0]})
    with pytest.raises(ValueError, match="empty track_id"):
        Tracks(track_id=[""], time=[0], x=[0], y=[0], heading=[0])


def test_select_and_replace() -> None:
    t = make_tracks(n_per_track=3)
    sub = t.select(t.track_id == "b")
    assert sub.track_ids() == ["b"] and len(sub) == 3
    assert sub.extra["std_x"].shape == (3,)
    np.testing.assert_array_equal(sub.x, t.x[3:])
    picked = t.select([5, 0])
    np.testing.assert_array_equal(picked.x, t.x[[5, 0]])
    assert picked.policy is not None and t.policy is not None
    np.testing.assert_array_equal(picked.policy, t.policy[[5, 0]])
    assert len(t.select(slice(0, 2))) == 2
    assert len(t.select([])) == 0
    with pytest.raises(ValueError, match="mask has 2 entries"):
        t.select(np.array([True, False]))
    moved = t.replace(x=t.x + 1.0)
    np.testing.assert_array_equal(moved.x, t.x + 1.0)
    np.testing.assert_array_equal(moved.y, t.y)
    with pytest.raises(ValueError):
        t.replace(x=t.x[:2])


def test_time_step_of_constructed_table_is_checked() -> None:
    t = Tracks(track_id=["a"] * 3, time=[0.0, 0.2, 0.1], x=[0] * 3, y=[0] * 3, heading=[0] * 3)
    with pytest.raises(ValueError, match="row 2: time not increasing"):
        t.time_step()


# --------------------------------------------------------------------------- atomic output


def test_atomic_output_leaves_nothing_on_error(tmp_path: Path) -> None:
    target = tmp_path / "out.csv"
    with pytest.raises(RuntimeError, match="boom"), atomic_output(target) as handle:
        handle.write("partial data\n")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_keeps_old_file_on_error(tmp_path: Path) -> None:
    target = tmp_path / "out.png"
    target.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt), atomic_output(target, "wb") as handle:
        handle.write(b"new, half written")
        raise KeyboardInterrupt
    assert target.read_bytes() == b"old"
    assert list(tmp_path.iterdir()) == [target]


def test_write_tracks_failing_mid_write_keeps_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "out.csv"
    target.write_text("old contents\n")
    calls = []

    def fail_replace(src: str, dst: str) -> None:
        calls.append(Path(src).read_text())
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", fail_replace)
    with pytest.raises(OSError, match="disk on fire"):
        write_tracks(make_tracks(), target)
    assert calls and calls[0].startswith("track_id,time")  # the data was being written
    assert target.read_text() == "old contents\n"
    assert list(tmp_path.iterdir()) == [target]


def test_write_tracks_failing_in_formatting_creates_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    original = tracks_mod._format_column

    def flaky(name: str, arr: np.ndarray, fmt: str | None) -> list[str]:
        if name == "heading":
            raise MemoryError("out of memory")
        return original(name, arr, fmt)

    monkeypatch.setattr(tracks_mod, "_format_column", flaky)
    with pytest.raises(MemoryError):
        write_tracks(make_tracks(), tmp_path / "out.csv")
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_success_and_permissions(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    atomic_write_text(target, "hello\n")
    assert target.read_text() == "hello\n"
    umask = os.umask(0o022)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    target.chmod(0o640)
    atomic_write_text(target, "again\n")
    assert target.read_text() == "again\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    assert list(tmp_path.iterdir()) == [target]


def test_atomic_output_follows_symlink(tmp_path: Path) -> None:
    real = tmp_path / "real.csv"
    real.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    atomic_write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_atomic_output_bad_mode(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="mode"), atomic_output(tmp_path / "x", "a"):  # type: ignore[call-overload]
        pass


# --------------------------------------------------------------------------- check_writable


def test_check_writable_missing_directory(tmp_path: Path) -> None:
    path = tmp_path / "nodir" / "y.csv"
    with pytest.raises(OutputPathError) as info:
        check_writable(path)
    assert (
        str(info.value)
        == f"cannot write {str(path)!r}: directory {str(path.parent)!r} does not exist"
    )
    assert not path.parent.exists()
    with pytest.raises(OutputPathError, match="does not exist"):
        write_tracks(make_tracks(), path)


def test_check_writable_relative_message(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputPathError) as info:
        check_writable("x/y.csv")
    assert str(info.value) == "cannot write 'x/y.csv': directory 'x' does not exist"


def test_check_writable_directory(tmp_path: Path) -> None:
    with pytest.raises(OutputPathError, match="it is a directory"):
        check_writable(tmp_path)
    with pytest.raises(OutputPathError, match="is not a directory"):
        (tmp_path / "file").write_text("")
        check_writable(tmp_path / "file" / "out.csv")


def test_check_writable_ok_creates_nothing(tmp_path: Path) -> None:
    check_writable(tmp_path / "new.csv")
    assert list(tmp_path.iterdir()) == []
    check_writable(os.devnull)


@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root may write anywhere"
)
def test_check_writable_read_only_directory(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OutputPathError, match="is not writable"):
            check_writable(ro / "out.csv")
    finally:
        ro.chmod(0o700)


def test_write_to_devnull() -> None:
    write_tracks(make_tracks(n_per_track=2), os.devnull)
    assert Path(os.devnull).exists() and not Path(os.devnull).is_file()


# --------------------------------------------------------------------------- wrap_angle


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_wrap_angle_range_and_trig(a: float) -> None:
    w = wrap_angle(a)
    assert isinstance(w, float)
    assert -math.pi < w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)
    assert wrap_angle(w) == w


@given(st.lists(st.floats(min_value=-math.pi, max_value=math.pi, exclude_min=True), max_size=10))
def test_wrap_angle_keeps_wrapped_values_exactly(values: list[float]) -> None:
    np.testing.assert_array_equal(wrap_angle(np.array(values)), np.array(values))


def test_wrap_angle_edges_and_shapes() -> None:
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(2 * math.pi) == 0.0
    out = wrap_angle(np.array([[4.0, -4.0], [-np.pi, np.nan]]))
    assert out.shape == (2, 2)
    np.testing.assert_allclose(out[0], [4.0 - 2 * np.pi, -4.0 + 2 * np.pi])
    assert out[1, 0] == np.pi and np.isnan(out[1, 1])
    assert isinstance(wrap_angle([1.0, 7.0]), np.ndarray)


# --------------------------------------------------------------------------- noisify


def big_tracks(n: int = 20000) -> Tracks:
    return Tracks(
        track_id=np.repeat(np.arange(n // 100).astype(str), 100),
        time=np.tile(np.arange(100) * 0.1, n // 100),
        x=np.linspace(-100, 100, n),
        y=np.linspace(50, -50, n),
        heading=np.linspace(-3.0, 3.0, n),
        speed=np.full(n, 8.0),
        policy=np.array(["merge"] * n),
        extra={"std_x": np.ones(n)},
    )


def test_noisify_same_seed_same_result_other_seed_differs() -> None:
    t = big_tracks(1000)
    a = noisify(t, rng=np.random.default_rng(42))
    b = noisify(t, rng=np.random.default_rng(42))
    c = noisify(t, rng=np.random.default_rng(43))
    for name in ("x", "y", "heading"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert not np.allclose(getattr(a, name), getattr(c, name))


def test_noisify_draws_in_row_order() -> None:
    t = big_tracks(1000)
    full = noisify(t, rng=np.random.default_rng(5))
    head = noisify(t.select(slice(0, 300)), rng=np.random.default_rng(5))
    np.testing.assert_array_equal(full.x[:300], head.x)
    np.testing.assert_array_equal(full.heading[:300], head.heading)


@pytest.mark.parametrize(("xy_std", "heading_std"), [(0.5, 0.5), (2.0, 0.1)])
def test_noisify_statistics(xy_std: float, heading_std: float) -> None:
    t = big_tracks(20000)
    noisy = noisify(t, xy_std, heading_std, rng=np.random.default_rng(7))
    nx, ny = noisy.x - t.x, noisy.y - t.y
    nh = wrap_angle(noisy.heading - t.heading)
    for noise, std in ((nx, xy_std), (ny, xy_std), (nh, heading_std)):
        assert abs(noise.std() / std - 1.0) < 0.03
        assert abs(noise.mean()) < 3 * std / math.sqrt(noise.size) * 1.5
    assert abs(np.corrcoef(nx, ny)[0, 1]) < 0.03
    assert np.all((noisy.heading > -np.pi) & (noisy.heading <= np.pi))
    # Ground truth and extras are kept unchanged.
    assert noisy.speed is t.speed and noisy.policy is t.policy
    assert noisy.extra["std_x"] is t.extra["std_x"]
    np.testing.assert_array_equal(noisy.time, t.time)
    np.testing.assert_array_equal(noisy.track_id, t.track_id)


def test_noisify_wraps_heading() -> None:
    n = 2000
    t = Tracks(
        track_id=["a"] * n,
        time=np.arange(n) * 0.1,
        x=np.zeros(n),
        y=np.zeros(n),
        heading=np.full(n, math.pi),
    )
    noisy = noisify(t, heading_std=0.5, rng=np.random.default_rng(3))
    assert np.all((noisy.heading > -np.pi) & (noisy.heading <= np.pi))
    assert np.any(noisy.heading < 0) and np.any(noisy.heading > 0)


def test_noisify_zero_std_is_identity() -> None:
    t = big_tracks(1000)
    noisy = noisify(t, 0.0, 0.0, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(noisy.x, t.x)
    np.testing.assert_array_equal(noisy.y, t.y)
    np.testing.assert_array_equal(noisy.heading, t.heading)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"xy_std": -0.1}, "xy_std"),
        ({"heading_std": -1.0}, "heading_std"),
        ({"xy_std": math.nan}, "xy_std"),
        ({"heading_std": math.inf}, "heading_std"),
    ],
)
def test_noisify_rejects_bad_std(kwargs: dict[str, float], name: str) -> None:
    with pytest.raises(ValueError, match=f"^{name} must be finite and >= 0"):
        noisify(big_tracks(100), rng=np.random.default_rng(0), **kwargs)


def test_noisify_requires_generator() -> None:
    with pytest.raises(TypeError, match="Generator"):
        noisify(big_tracks(100), rng=0)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- time-step bounds


def _times(times: list[float]) -> str:
    return HEADER + "".join(f"a,{t!r},{i},0,0\n" for i, t in enumerate(times))


@pytest.mark.parametrize(
    ("times", "fragment"),
    [
        pytest.param([0, 100, 200], "time step 100 is implausible for seconds (steps from 0.001 s "
                     "to 10 s are accepted); is time in milliseconds? divide it by 1000", id="ms"),
        pytest.param([0, 40_000, 80_000], "time step 40000 is implausible for seconds (steps "
                     "from 0.001 s to 10 s are accepted); is time in microseconds? divide it by "
                     "1000000", id="us"),
        pytest.param([0, 1e8, 3e8], "is time in nanoseconds? divide it by 1000000000", id="ns"),
        pytest.param([0, 1e12, 2e12], "time step 1e+12 is implausible for seconds (steps from "
                     "0.001 s to 10 s are accepted); the time column must be in seconds",
                     id="no unit"),
        pytest.param([0, 0.1 / 3600, 0.2 / 3600], "time step 2.77777778e-05 is implausibly short "
                     "for seconds (steps from 0.001 s to 10 s are accepted); is time in minutes "
                     "(multiply it by 60) or hours (multiply it by 3600)?", id="hours"),
        pytest.param([0, 1e-7, 2e-7], "implausibly short for seconds (steps from 0.001 s to 10 s "
                     "are accepted); the time column must be in seconds", id="too short"),
    ],
)  # fmt: skip
def test_an_implausible_time_step_says_which_unit_it_seems_to_be(
    tmp_path: Path, times: list[float], fragment: str
) -> None:
    with pytest.raises(TrackFileError) as info:
        read_tracks(write(tmp_path, _times(times)))
    assert (info.value.row, info.value.column) == (3, "time")
    assert fragment in info.value.reason, info.value.reason


def test_time_step_bounds_are_inclusive(tmp_path: Path) -> None:
    assert tracks_mod.TIME_STEP_MIN == 1e-3 and tracks_mod.TIME_STEP_MAX == 10.0
    for step in (1e-3, 10.0):
        t = read_tracks(write(tmp_path, _times([0, step, 2 * step, 5 * step])))
        assert t.time_step() == pytest.approx(step)
    with pytest.raises(TrackFileError, match=r"time step 10\.5 is implausible"):
        read_tracks(write(tmp_path, _times([0, 10.5, 21.0])))


def test_an_implausible_step_is_named_at_the_first_second_row(tmp_path: Path) -> None:
    # track b's second row (line 4) comes before track a's (line 5)
    text = HEADER + "a,0,0,0,0\nb,0,0,0,0\nb,100,1,0,0\na,100,1,0,0\n"
    with pytest.raises(TrackFileError, match="milliseconds") as info:
        read_tracks(write(tmp_path, text))
    assert info.value.row == 4


def test_check_time_structure_of_a_table() -> None:
    def table(times: list[float], ids: list[str] | None = None) -> Tracks:
        n = len(times)
        return Tracks(track_id=ids or ["a"] * n, time=times, x=[0] * n, y=[0] * n,
                      heading=[0] * n)  # fmt: skip

    assert tracks_mod.check_time_structure(table([0.0, 0.04, 0.08])) == pytest.approx(0.04)
    assert tracks_mod.check_time_structure(table([0.0, 5.0], ["a", "b"])) is None  # no step
    ms = table([0.0, 100.0, 200.0])
    with pytest.raises(tracks_mod.TimeStructureError) as info:
        tracks_mod.check_time_structure(ms)
    assert (info.value.index, info.value.step) == (1, 100.0)
    back = pickle.loads(pickle.dumps(info.value))
    assert (back.index, back.reason, back.step) == (1, info.value.reason, 100.0)
    assert ms.time_step() == 100.0  # the table's own step is not bounded, only files are
    with pytest.raises(tracks_mod.TimeStructureError) as info:
        tracks_mod.check_time_structure(table([0.0, 0.2, 0.1]))
    assert info.value.step is None and "time not increasing" in info.value.reason


# --------------------------------------------------------------------------- indicator column


def _with_indicator(n_per_track: int = 5, ids: tuple[str, ...] = ("a", "b")) -> Tracks:
    t = make_tracks(n_per_track, ids)
    codes = np.arange(len(t)) % 3  # none, right, left, none, ...
    return t.replace(indicator=codes.astype(np.int8))


def test_indicator_column_round_trips_as_names(tmp_path: Path) -> None:
    original = _with_indicator()
    assert original.indicator is not None and original.indicator.dtype == np.int8
    path = tmp_path / "out.csv"
    write_tracks(original, path)
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    # after the other optional columns, before the extras
    assert header[5:] == ["speed", "yaw_rate", "lane_id", "policy", "indicator", "std_x", "note"]
    col = header.index("indicator")
    written = [line.split(",")[col] for line in lines[1:4]]
    assert written == ["none", "right", "left"]
    back = read_tracks(path)
    assert back.columns() == original.columns()
    assert back.indicator is not None and back.indicator.dtype == np.int8
    np.testing.assert_array_equal(back.indicator, original.indicator)
    # kept by select, replace and noisify (without a model: unchanged)
    np.testing.assert_array_equal(back.select([4, 1]).indicator, original.indicator[[4, 1]])
    np.testing.assert_array_equal(back.replace(x=back.x + 1).indicator, original.indicator)
    noisy = noisify(back, rng=np.random.default_rng(0))
    assert noisy.indicator is back.indicator


def test_a_file_without_the_indicator_column_reads_and_writes_as_before(tmp_path: Path) -> None:
    text = "track_id,time,x,y,heading,policy\na,0.0,0,0,0,merge\na,0.1,1,0,0,lane_keep\n"
    t = read_tracks(write(tmp_path, text))
    assert t.indicator is None and "indicator" not in t.columns()
    write_tracks(t, tmp_path / "again.csv")
    assert (tmp_path / "again.csv").read_text().splitlines()[
        0
    ] == "track_id,time,x,y,heading,policy"
    assert t.select([1]).indicator is None
    assert noisify(t, rng=np.random.default_rng(0)).indicator is None


def test_indicator_names_are_read_with_surrounding_spaces_as_policies_are(tmp_path: Path) -> None:
    text = "track_id,time,x,y,heading,indicator\na,0.0,0,0,0, right\na,0.1,0,0,0,left \n"
    t = read_tracks(write(tmp_path, text))
    assert t.indicator is not None
    np.testing.assert_array_equal(t.indicator, [1, 2])


@pytest.mark.parametrize(
    ("value", "shown"), [("blinking", "'blinking'"), ("", "''"), ("Right", "'Right'"), ("1", "'1'")]
)
def test_a_bad_indicator_names_file_line_and_column(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, value: str, shown: str
) -> None:
    monkeypatch.chdir(tmp_path)
    rows = [f"a,{i / 10:.1f},{i},0,0,none\n" for i in range(3)] + [f"a,0.3,3,0,0,{value}\n"]
    Path("tracks.csv").write_text("track_id,time,x,y,heading,indicator\n" + "".join(rows))
    with pytest.raises(TrackFileError) as info:
        read_tracks("tracks.csv")
    assert str(info.value) == (
        f"tracks.csv: line 5, column 'indicator': unknown indicator {shown}; "
        "expected 'none', 'right' or 'left'"
    )
    assert (info.value.row, info.value.column) == (5, "indicator")


def test_tracks_validates_indicator_codes_and_names() -> None:
    base = {"track_id": ["a", "a"], "time": [0, 0.1], "x": [0, 0], "y": [0, 0], "heading": [0, 0]}
    by_name = Tracks(**base, indicator=["left", "none"])  # type: ignore[arg-type]
    assert by_name.indicator is not None
    np.testing.assert_array_equal(by_name.indicator, [2, 0])
    with pytest.raises(ValueError, match="unknown indicator 'up' at row 1"):
        Tracks(**base, indicator=["none", "up"])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown indicator code 3 at row 0"):
        Tracks(**base, indicator=np.array([3, 0]))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="column 'indicator' has shape"):
        Tracks(**base, indicator=np.zeros(3, np.int8))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="standard column"):
        Tracks(**base, extra={"indicator": np.array(["none", "none"])})  # type: ignore[arg-type]


def _drivers(n_tracks: int, rows: int, code: int = 1) -> Tracks:
    n = n_tracks * rows
    return Tracks(
        track_id=np.repeat([f"car{k}" for k in range(n_tracks)], rows),
        time=np.tile(np.arange(rows) * 0.1, n_tracks),
        x=np.zeros(n),
        y=np.zeros(n),
        heading=np.zeros(n),
        indicator=np.full(n, code, dtype=np.int8),
    )


def _binomial_bounds(n: int, p: float) -> tuple[float, float]:
    """Counts outside these have probability below 1e-6 (either side) for Binomial(n, p)."""
    from scipy.stats import binom

    lo, hi = binom.interval(1.0 - 2e-6, n, p)
    return float(lo), float(hi)


def test_noisify_draws_indicator_compliance_once_per_driver() -> None:
    from predictor.indicators import IndicatorModel

    t = _drivers(400, 30)  # every driver shows right all along
    model = IndicatorModel(compliance=0.3, miss_rate=0.0, false_rate=0.0)
    sensed = noisify(t, rng=np.random.default_rng(11), indicator_model=model).indicator
    assert sensed is not None
    per_driver = sensed.reshape(400, 30)
    # a driver is all right (complies, no detection errors here) or all dark: never mixed
    lit = per_driver.all(axis=1)
    assert np.all(lit | (per_driver == 0).all(axis=1))
    lo, hi = _binomial_bounds(400, 0.3)
    assert lo <= lit.sum() <= hi
    # the same seed draws the same drivers, another seed others
    again = noisify(t, rng=np.random.default_rng(11), indicator_model=model).indicator
    np.testing.assert_array_equal(again, sensed)
    other = noisify(t, rng=np.random.default_rng(12), indicator_model=model).indicator
    assert not np.array_equal(other, sensed)


def test_noisify_detection_rates_are_the_models() -> None:
    from predictor.indicators import IndicatorModel

    model = IndicatorModel(compliance=1.0, miss_rate=0.2, false_rate=0.05)
    right = _drivers(50, 400, code=1)
    seen = noisify(right, rng=np.random.default_rng(3), indicator_model=model).indicator
    assert seen is not None and set(np.unique(seen)) <= {0, 1}  # a lit one is missed, not flipped
    lo, hi = _binomial_bounds(len(right), 0.2)
    assert lo <= np.sum(seen == 0) <= hi
    dark = _drivers(50, 400, code=0)
    seen = noisify(dark, rng=np.random.default_rng(4), indicator_model=model).indicator
    assert seen is not None
    lo, hi = _binomial_bounds(len(dark), 0.05)
    assert lo <= np.sum(seen != 0) <= hi
    # a false detection is right or left, equally
    lo, hi = _binomial_bounds(int(np.sum(seen != 0)), 0.5)
    assert lo <= np.sum(seen == 1) <= hi


def test_noisify_with_an_indicator_model_keeps_the_position_noise() -> None:
    from predictor.indicators import IndicatorModel

    t = _with_indicator(20)
    plain = noisify(t, rng=np.random.default_rng(8))
    sensed = noisify(t, rng=np.random.default_rng(8), indicator_model=IndicatorModel())
    for name in ("x", "y", "heading"):
        np.testing.assert_array_equal(getattr(sensed, name), getattr(plain, name))
    np.testing.assert_array_equal(plain.indicator, t.indicator)


def test_noisify_indicator_model_needs_the_column_and_a_model() -> None:
    from predictor.indicators import IndicatorModel

    with pytest.raises(ValueError, match="needs the indicator column"):
        noisify(make_tracks(), rng=np.random.default_rng(0), indicator_model=IndicatorModel())
    with pytest.raises(TypeError, match="IndicatorModel"):
        noisify(_with_indicator(), rng=np.random.default_rng(0), indicator_model=0.5)  # type: ignore[arg-type]
