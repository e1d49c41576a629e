"""Trajectory tables: the CSV interchange format, its validation, atomic output and noise.

A trajectory table has one row per track and time (see docs/conventions.md):
``track_id,time,x,y,heading`` are required; ``speed,yaw_rate,lane_id,policy,indicator``
are optional ground-truth columns; any other column is kept as an *extra* (``std_*``
columns as numbers, the rest as text) so that a command that only changes a few columns
writes the others back unchanged.

``indicator`` is the turn indicator a car shows (``none``, ``right``, ``left`` in the
file; held as the int8 codes 0, 1, 2 of :mod:`predictor.indicators`): SUMO's ground truth
from ``roundabout record --indicator``, or what a sensor saw after ``roundabout noisify``
with an indicator model. A file without it reads as before (``Tracks.indicator`` None).

Units: time s, x and y m, heading rad (counter-clockwise from +x), speed m/s,
yaw_rate rad/s.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import math
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import AbstractContextManager
from typing import IO, Any, BinaryIO, Literal, TextIO, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from predictor.indicators import INDICATOR_NAMES, IndicatorModel, sense

__all__ = [
    "DEFAULT_FLOAT_FORMATS",
    "INDICATORS",
    "NUMERIC_COLUMNS",
    "OPTIONAL_COLUMNS",
    "POLICIES",
    "REQUIRED_COLUMNS",
    "TIME_STEP_ATOL",
    "TIME_STEP_MAX",
    "TIME_STEP_MIN",
    "TIME_STEP_RTOL",
    "OutputPathError",
    "TimeStructureError",
    "TrackFileError",
    "Tracks",
    "atomic_output",
    "atomic_write_text",
    "check_time_structure",
    "check_writable",
    "located",
    "noisify",
    "read_tracks",
    "sense_indicators",
    "wrap_angle",
    "write_tracks",
]

StrPath = str | os.PathLike[str]
FloatArray = NDArray[np.float64]
StrArray = NDArray[np.str_]
IndexArray = NDArray[np.intp]

REQUIRED_COLUMNS: tuple[str, ...] = ("track_id", "time", "x", "y", "heading")
"""Columns every trajectory file must have, in output order."""

OPTIONAL_COLUMNS: tuple[str, ...] = ("speed", "yaw_rate", "lane_id", "policy", "indicator")
"""Optional ground-truth columns, in output order (after the required ones)."""

NUMERIC_COLUMNS: frozenset[str] = frozenset({"time", "x", "y", "heading", "speed", "yaw_rate"})
"""Columns parsed as finite floats; extra columns named ``std_*`` are numeric too."""

POLICIES: tuple[str, ...] = ("lane_keep", "merge")
"""The allowed values of the ``policy`` column."""

INDICATORS: tuple[str, ...] = INDICATOR_NAMES
"""The allowed values of the ``indicator`` column, in code order (``none`` is 0, ``right``
1, ``left`` 2: :data:`predictor.indicators.INDICATOR_NAMES`)."""

DEFAULT_FLOAT_FORMATS: Mapping[str, str] = {
    "time": "%.6f",
    "x": "%.4f",
    "y": "%.4f",
    "heading": "%.6f",
    "speed": "%.4f",
    "yaw_rate": "%.6f",
}
"""printf-style formats of the numeric columns; other numeric (``std_*``) columns use
``%.6f``. Time is written to the microsecond so that steps such as 1/30 s stay uniform
within :data:`TIME_STEP_ATOL` when read back."""

TIME_STEP_RTOL = 1e-6
"""Relative tolerance (of the time step) of the uniform-step checks."""

TIME_STEP_ATOL = 2e-6
"""Absolute floor (s) of the uniform-step tolerance: covers times written to 1 us."""

TIME_STEP_MIN = 1e-3
"""Shortest common time step (s) a trajectory file may have: 1 ms, i.e. 1 kHz.

Recorded data come at 10 Hz (INTERACTION, ``roundabout record``), 25 Hz (rounD) or at
SUMO's step (0.01 to 1 s); a shorter step is almost surely time in another unit
(minutes or hours), see :func:`check_time_structure`."""

TIME_STEP_MAX = 10.0
"""Longest common time step (s) a trajectory file may have: 10 s.

A longer step is almost surely time in milliseconds (a 10 Hz recording in ms has a step
of 100), microseconds or nanoseconds, or frame numbers at a high rate; a car moves
about 100 m in 10 s in a roundabout, so no tracker could follow it anyway."""

_EXTRA_FLOAT_FORMAT = "%.6f"
_SHOW_MAX = 40


def located(
    path: str,
    reason: str,
    *,
    line: int | None = None,
    column: str | int | None = None,
    attribute: str | None = None,
) -> str:
    """``PATH: line L, column 'C', attribute 'A': REASON`` (the parts that are known).

    A column given by name is quoted; by number (a character position in an XML file),
    not.
    """
    where = []
    if line is not None:
        where.append(f"line {line}")
    if isinstance(column, str):
        where.append(f"column {column!r}")
    elif column is not None:
        where.append(f"column {column}")
    if attribute is not None:
        where.append(f"attribute {attribute!r}")
    prefix = f"{path}: {', '.join(where)}" if where else path
    return f"{prefix}: {reason}"


class TrackFileError(ValueError):
    """A trajectory file that cannot be read: missing, malformed or failing validation.

    ``str(error)`` is one line naming the file, line and column, for example
    ``tracks.csv: line 12, column 'x': not a number: 'abc'``.

    Attributes:
        path: The file, as given by the caller.
        row: 1-based line number in the file (the header is line 1), or None when the
            problem is not about one line.
        column: Column name, or None when the problem is not about one column.
        reason: What is wrong, without the location.
    """

    def __init__(
        self, path: StrPath, reason: str, *, row: int | None = None, column: str | None = None
    ) -> None:
        self.path = os.fspath(path)
        self.reason = reason
        self.row = row
        self.column = column
        super().__init__(str(self))

    def __str__(self) -> str:
        return located(self.path, self.reason, line=self.row, column=self.column)

    def __reduce__(self) -> tuple[Any, ...]:
        return (
            self.__class__,
            (self.path, self.reason),
            {"row": self.row, "column": self.column},
        )


class OutputPathError(ValueError):
    """An output path that cannot be written (missing directory, a directory, read-only).

    Attributes:
        path: The output path, as given by the caller.
        reason: What is wrong with it.
    """

    def __init__(self, path: StrPath, reason: str) -> None:
        self.path = os.fspath(path)
        self.reason = reason
        super().__init__(f"cannot write {self.path!r}: {reason}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (self.__class__, (self.path, self.reason))


class TimeStructureError(ValueError):
    """The time structure of a table breaks at one row (see :func:`check_time_structure`).

    Attributes:
        index: 0-based row index into the table where it first breaks.
        reason: What is wrong, without the location.
        step: The common time step when it is the step that is implausible (outside
            :data:`TIME_STEP_MIN` .. :data:`TIME_STEP_MAX`), else None.
    """

    def __init__(self, index: int, reason: str, step: float | None = None) -> None:
        self.index = index
        self.reason = reason
        self.step = step
        super().__init__(f"row {index}: {reason}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (self.__class__, (self.index, self.reason, self.step))


def _show(value: str) -> str:
    """Quote a field value for an error message, shortened if long."""
    if len(value) > _SHOW_MAX:
        value = value[: _SHOW_MAX - 3] + "..."
    return repr(value)


def _is_numeric_column(name: str) -> bool:
    return name in NUMERIC_COLUMNS or name.startswith("std_")


@dataclasses.dataclass(frozen=True, eq=False)
class Tracks:
    """A column-oriented trajectory table of N rows (one row per track and time).

    Arrays are stored as given (converted with ``np.asarray``, not copied when already of
    the right dtype); do not modify them in place. Rows of one track are expected in
    increasing time order, as :func:`read_tracks` guarantees.

    Attributes:
        track_id: (N,) str, the track (vehicle) of each row; never empty.
        time: (N,) float64, time stamp, s.
        x: (N,) float64, position x, m.
        y: (N,) float64, position y, m.
        heading: (N,) float64, heading, rad counter-clockwise from +x.
        speed: (N,) float64 speed, m/s, or None.
        yaw_rate: (N,) float64 yaw rate, rad/s, or None.
        lane_id: (N,) str lane id, or None.
        policy: (N,) str policy (``lane_keep`` or ``merge``), or None.
        indicator: (N,) int8 turn indicator codes (0 none, 1 right, 2 left), or None;
            given as codes or as the names ``none``, ``right``, ``left``.
        extra: Other columns in output order, each (N,): ``std_*`` columns float64, columns
            read from a file otherwise str; int, bool and float arrays are accepted too.
    """

    track_id: StrArray
    time: FloatArray
    x: FloatArray
    y: FloatArray
    heading: FloatArray
    speed: FloatArray | None = None
    yaw_rate: FloatArray | None = None
    lane_id: StrArray | None = None
    policy: StrArray | None = None
    indicator: NDArray[np.int8] | None = None
    extra: Mapping[str, NDArray[Any]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        track_id = np.asarray(self.track_id, dtype=np.str_)
        if track_id.ndim != 1:
            raise ValueError(f"track_id must be 1-D, got shape {track_id.shape}")
        n = track_id.shape[0]
        set_(self, "track_id", track_id)
        for name in ("time", "x", "y", "heading", "speed", "yaw_rate"):
            value = getattr(self, name)
            if value is None:
                continue
            set_(self, name, _column(name, np.asarray(value, dtype=np.float64), n))
        for name in ("lane_id", "policy"):
            value = getattr(self, name)
            if value is None:
                continue
            set_(self, name, _column(name, np.asarray(value, dtype=np.str_), n))
        if self.indicator is not None:
            set_(self, "indicator", _column("indicator", _indicator_codes(self.indicator), n))
        extra: dict[str, NDArray[Any]] = {}
        for name, value in self.extra.items():
            if not isinstance(name, str) or not name.strip():
                raise ValueError(f"extra column names must be non-empty str, got {name!r}")
            if name in REQUIRED_COLUMNS or name in OPTIONAL_COLUMNS:
                raise ValueError(f"extra column {name!r} is a standard column; pass it as a field")
            arr = np.asarray(value)
            if arr.dtype.kind not in "UfiubO":
                raise ValueError(f"extra column {name!r} has unsupported dtype {arr.dtype}")
            if arr.dtype.kind == "O":
                arr = arr.astype(np.str_)
            if _is_numeric_column(name):
                arr = arr.astype(np.float64, copy=False)
            extra[name] = _column(name, arr, n)
        set_(self, "extra", extra)
        if n and np.any(track_id == ""):
            raise ValueError(f"empty track_id at row {int(np.argmax(track_id == ''))}")
        if self.policy is not None:
            bad = ~np.isin(self.policy, POLICIES)
            if np.any(bad):
                i = int(np.argmax(bad))
                raise ValueError(
                    f"unknown policy {str(self.policy[i])!r} at row {i}; expected one of {POLICIES}"
                )

    def __len__(self) -> int:
        return int(self.track_id.shape[0])

    def columns(self) -> list[str]:
        """Return the column names in output order: required, optional present, extras."""
        cols = list(REQUIRED_COLUMNS)
        cols += [c for c in OPTIONAL_COLUMNS if getattr(self, c) is not None]
        cols += list(self.extra)
        return cols

    def column(self, name: str) -> NDArray[Any]:
        """Return the (N,) array of one column by name (standard or extra).

        Raises:
            KeyError: No such column.
        """
        if name in REQUIRED_COLUMNS or name in OPTIONAL_COLUMNS:
            value: NDArray[Any] | None = getattr(self, name)
            if value is not None:
                return value
        elif name in self.extra:
            return self.extra[name]
        raise KeyError(f"no column {name!r}; columns are {self.columns()}")

    def track_ids(self) -> list[str]:
        """Return the distinct track ids in order of first appearance."""
        return [tid for tid, _ in self.groups()]

    def groups(self) -> list[tuple[str, IndexArray]]:
        """Return ``(track_id, rows)`` per track, tracks in order of first appearance.

        ``rows`` is an (M,) intp array of the row indices of that track, in row order (time
        order for a table from :func:`read_tracks`).
        """
        n = len(self)
        if n == 0:
            return []
        uniq, first, inverse = np.unique(self.track_id, return_index=True, return_inverse=True)
        order = np.argsort(first, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        key = rank[inverse.reshape(-1)]
        rows = np.argsort(key, kind="stable").astype(np.intp)
        bounds = np.cumsum(np.bincount(key, minlength=uniq.size))[:-1]
        parts = np.split(rows, bounds)
        return [(str(uniq[u]), part) for u, part in zip(order, parts, strict=True)]

    def select(
        self, rows: NDArray[np.bool_] | NDArray[np.integer[Any]] | Sequence[int] | slice
    ) -> Tracks:
        """Return the table of the selected rows.

        Args:
            rows: An (N,) boolean mask, a 1-D array or sequence of row indices (in the order
                wanted), or a slice.

        Raises:
            ValueError: A mask of the wrong length, or an index array that is not 1-D.
        """
        if isinstance(rows, slice):
            index: slice | NDArray[Any] = rows
        else:
            arr = np.asarray(rows)
            if arr.ndim != 1:
                raise ValueError(f"rows must be 1-D, got shape {arr.shape}")
            if arr.dtype == np.bool_:
                if arr.shape[0] != len(self):
                    raise ValueError(f"mask has {arr.shape[0]} entries for {len(self)} rows")
            elif arr.size == 0:
                arr = arr.astype(np.intp)
            elif arr.dtype.kind not in "iu":
                raise ValueError(f"rows must be a boolean mask or integer indices, got {arr.dtype}")
            index = arr

        def pick(a: NDArray[Any] | None) -> NDArray[Any] | None:
            return None if a is None else a[index]

        return Tracks(
            track_id=self.track_id[index],
            time=self.time[index],
            x=self.x[index],
            y=self.y[index],
            heading=self.heading[index],
            speed=pick(self.speed),
            yaw_rate=pick(self.yaw_rate),
            lane_id=pick(self.lane_id),
            policy=pick(self.policy),
            indicator=pick(self.indicator),
            extra={k: v[index] for k, v in self.extra.items()},
        )

    def replace(self, **fields: Any) -> Tracks:
        """Return a copy with some fields replaced (validated like the constructor)."""
        return dataclasses.replace(self, **fields)

    def time_step(self) -> float:
        """Return the common time step of all tracks, s.

        The step is fitted over all consecutive time differences (gaps of k steps count k
        times). The time structure is checked as in :func:`read_tracks`.

        Raises:
            ValueError: No track has two rows, or the time structure is invalid (times not
                increasing within a track, non-uniform step, different steps across tracks).
        """
        try:
            step = _time_step(self.time, self.groups())
        except TimeStructureError as err:
            raise ValueError(f"row {err.index}: {err.reason}") from None
        if step is None:
            raise ValueError("no track has two rows, so there is no time step")
        return step


def _column(name: str, arr: NDArray[Any], n: int) -> NDArray[Any]:
    if arr.shape != (n,):
        raise ValueError(f"column {name!r} has shape {arr.shape}, expected ({n},)")
    return arr


def _indicator_codes(value: ArrayLike) -> NDArray[np.int8]:
    """int8 codes of an indicator column given as codes or names; ValueError at a bad row."""
    arr = np.asarray(value)
    if arr.dtype.kind in "UO":
        names = arr.astype(np.str_)
        codes = np.zeros(names.shape, dtype=np.int8)
        known = np.zeros(names.shape, dtype=bool)
        for code, name in enumerate(INDICATORS):
            hit = names == name
            codes[hit], known[hit] = code, True
        if not np.all(known):
            i = int(np.argmax(~known.reshape(-1)))
            raise ValueError(
                f"unknown indicator {str(names.reshape(-1)[i])!r} at row {i}; expected one of "
                f"{INDICATORS}"
            )
        return codes
    if arr.dtype.kind not in "iu" and arr.size:
        raise ValueError(f"column 'indicator' must hold codes or names, got dtype {arr.dtype}")
    bad = ((arr < 0) | (arr >= len(INDICATORS))).reshape(-1)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ValueError(
            f"unknown indicator code {arr.reshape(-1)[i].item()!r} at row {i}; "
            "expected 0 (none), 1 (right) or 2 (left)"
        )
    return arr.astype(np.int8, copy=False)


def _step_tolerance(step: float) -> float:
    return max(TIME_STEP_RTOL * step, TIME_STEP_ATOL)


def _unit_step(dt: FloatArray) -> tuple[float, NDArray[np.float64]]:
    """Fit the step of positive differences ``dt`` (M,) s; return (step s, steps per dt (M,))."""
    smallest = float(dt.min())
    unit = dt[dt - smallest <= 2.0 * _step_tolerance(smallest)]
    step = float(unit.mean())
    return step, np.maximum(np.rint(dt / step), 1.0)


def _off_grid(dt: FloatArray, step: float, k: NDArray[np.float64]) -> NDArray[np.bool_]:
    """True where a difference of k steps deviates from k * step by more than k tolerances."""
    result: NDArray[np.bool_] = np.abs(dt - k * step) > k * _step_tolerance(step)
    return result


def _time_step(time: FloatArray, groups: list[tuple[str, IndexArray]]) -> float | None:
    """Check the time structure of a table and return its common step (s), or None.

    Raises:
        TimeStructureError: At the row index where the structure first breaks.
    """
    if not np.all(np.isfinite(time)):
        raise TimeStructureError(int(np.argmax(~np.isfinite(time))), "time is not finite")
    per_track: list[tuple[str, IndexArray, FloatArray, float]] = []
    for tid, rows in groups:
        if rows.size < 2:
            continue
        t = time[rows]
        dt = np.diff(t)
        bad = np.flatnonzero(dt <= 0.0)
        if bad.size:
            j = int(bad[0])
            raise TimeStructureError(
                int(rows[j + 1]),
                f"time not increasing in track {tid!r}: {t[j + 1]:.9g} s after {t[j]:.9g} s",
            )
        step, k = _unit_step(dt)
        bad = np.flatnonzero(_off_grid(dt, step, k))
        if bad.size:
            j = int(bad[0])
            raise TimeStructureError(
                int(rows[j + 1]),
                f"non-uniform time step in track {tid!r}: {dt[j]:.9g} s from {t[j]:.9g} s to "
                f"{t[j + 1]:.9g} s is not a whole number of its {step:.9g} s steps",
            )
        per_track.append((tid, rows, dt, step))
    if not per_track:
        return None
    all_dt = np.concatenate([p[2] for p in per_track])
    step, _ = _unit_step(all_dt)
    first_bad: tuple[int, str, float] | None = None
    for tid, rows, dt, own_step in per_track:
        k = np.maximum(np.rint(dt / step), 1.0)
        bad = np.flatnonzero(_off_grid(dt, step, k))
        if bad.size and (first_bad is None or int(rows[bad[0] + 1]) < first_bad[0]):
            first_bad = (int(rows[bad[0] + 1]), tid, own_step)
    if first_bad is not None:
        index, tid, own_step = first_bad

        def mismatch(other: float) -> float:
            ratio = max(other, own_step) / min(other, own_step)
            return abs(ratio - round(ratio))

        other_tid, _, _, other_step = max(
            (p for p in per_track if p[0] != tid), key=lambda p: mismatch(p[3])
        )
        raise TimeStructureError(
            index,
            f"tracks have different time steps: {own_step:.9g} s in track {tid!r}, "
            f"{other_step:.9g} s in track {other_tid!r}",
        )
    # Least-squares step over all differences, each a whole number of steps.
    k_all = np.maximum(np.rint(all_dt / step), 1.0)
    return float(all_dt.sum() / k_all.sum())


#: Units a time column may have been written in by mistake, with their size in seconds:
#: the larger ones explain a step above TIME_STEP_MAX, the smaller ones one below the min.
_LARGE_UNITS: tuple[tuple[str, int], ...] = (
    ("milliseconds", 1000),
    ("microseconds", 1_000_000),
    ("nanoseconds", 1_000_000_000),
)
_SMALL_UNITS: tuple[tuple[str, int], ...] = (("minutes", 60), ("hours", 3600))


def _implausible_step(step: float) -> str | None:
    """Why a common time step of ``step`` (in the file's time unit) is not seconds, or None."""
    if TIME_STEP_MIN <= step <= TIME_STEP_MAX:
        return None
    bounds = f"steps from {TIME_STEP_MIN:g} s to {TIME_STEP_MAX:g} s are accepted"
    if step > TIME_STEP_MAX:
        fits = [(u, f) for u, f in _LARGE_UNITS if TIME_STEP_MIN <= step / f <= TIME_STEP_MAX]
        hint = (
            f"is time in {fits[0][0]}? divide it by {fits[0][1]}"
            if fits
            else "the time column must be in seconds"
        )
        return f"time step {step:.9g} is implausible for seconds ({bounds}); {hint}"
    fits = [(u, f) for u, f in _SMALL_UNITS if TIME_STEP_MIN <= step * f <= TIME_STEP_MAX]
    hint = (
        "is time in " + " or ".join(f"{u} (multiply it by {f})" for u, f in fits) + "?"
        if fits
        else "the time column must be in seconds"
    )
    return f"time step {step:.9g} is implausibly short for seconds ({bounds}); {hint}"


def check_time_structure(tracks: Tracks) -> float | None:
    """Check a table's time structure as :func:`read_tracks` does; return its step, s.

    The checks: finite times, strictly increasing within each track, one uniform step
    (gaps of whole steps allowed) shared by all tracks, and that step plausible for
    seconds: from :data:`TIME_STEP_MIN` (1 ms) to :data:`TIME_STEP_MAX` (10 s). A step
    outside says what unit the time column seems to be in and how to convert it, for
    example ``time step 100 is implausible for seconds (...); is time in milliseconds?
    divide it by 1000``. (:meth:`Tracks.time_step` checks the structure but not the
    bounds.)

    Args:
        tracks: The table.

    Returns:
        The common time step (s), or None when no track has two rows (nothing to check).

    Raises:
        TimeStructureError: At the row where the structure first breaks; an implausible
            step is reported at the earliest second row of a track.
    """
    groups = tracks.groups()
    step = _time_step(tracks.time, groups)
    if step is None:
        return None
    reason = _implausible_step(step)
    if reason is not None:
        first = min(int(rows[1]) for _, rows in groups if rows.size > 1)
        raise TimeStructureError(first, reason, step)
    return step


# --------------------------------------------------------------------------- reading


def read_tracks(path: StrPath) -> Tracks:
    """Read and validate a trajectory CSV file.

    Validation (each failure a :class:`TrackFileError` naming file, line and column): the
    file exists and is UTF-8 text with a header line; the required columns
    ``track_id,time,x,y,heading`` are present and no column name is repeated; every row has
    as many fields as the header; numeric columns (time, x, y, heading, speed, yaw_rate,
    ``std_*``) hold finite numbers; ``policy`` is ``lane_keep`` or ``merge``;
    ``indicator`` is ``none``, ``right`` or ``left``; track ids are not empty. Rows of
    different tracks may be interleaved, but each track's own rows must have strictly
    increasing time, with a uniform step where a gap of a whole number of steps (missing
    measurements) is allowed; all tracks must share that step (tolerance
    :data:`TIME_STEP_RTOL` of the step, at least :data:`TIME_STEP_ATOL` s, per step), and
    the step must be plausible for seconds, from :data:`TIME_STEP_MIN` (1 ms) to
    :data:`TIME_STEP_MAX` (10 s): a step of 100 is refused as time in milliseconds, with
    the fix (:func:`check_time_structure`).

    Blank lines are skipped. A file with only a header gives an empty table; a track of
    one row is allowed (callers decide what is too short). Values are taken as written:
    heading is not wrapped.

    Args:
        path: The CSV file.

    Returns:
        The table, rows in file order; columns other than the standard ones in ``extra``.

    Raises:
        TrackFileError: The file is missing, unreadable or invalid.
    """
    name = os.fspath(path)
    try:
        handle = open(name, encoding="utf-8-sig", newline="")
    except FileNotFoundError:
        raise TrackFileError(name, "file not found") from None
    except IsADirectoryError:
        raise TrackFileError(name, "is a directory, not a file") from None
    except PermissionError:
        raise TrackFileError(name, "permission denied") from None
    except OSError as err:
        raise TrackFileError(name, f"cannot open: {err.strerror or err}") from None
    with handle:
        reader = csv.reader(handle, strict=True)
        try:
            return _parse(name, reader)
        except UnicodeDecodeError:
            raise TrackFileError(name, "not UTF-8 text") from None
        except csv.Error as err:
            raise TrackFileError(name, f"malformed CSV: {err}", row=reader.line_num) from None
        except OSError as err:
            raise TrackFileError(name, f"cannot read: {err.strerror or err}") from None


def _blank(fields: list[str]) -> bool:
    return not fields or (len(fields) == 1 and not fields[0].strip())


def _parse(name: str, reader: Any) -> Tracks:
    header: list[str] | None = None
    for fields in reader:
        if not _blank(fields):
            header = [f.strip() for f in fields]
            break
    if header is None:
        raise TrackFileError(name, "file is empty (no header line)")
    header_line: int = reader.line_num
    seen: set[str] = set()
    for pos, col in enumerate(header, start=1):
        if not col:
            raise TrackFileError(name, f"empty column name (field {pos})", row=header_line)
        if col in seen:
            raise TrackFileError(name, "duplicate column name", row=header_line, column=col)
        seen.add(col)
    missing = [c for c in REQUIRED_COLUMNS if c not in seen]
    if missing:
        raise TrackFileError(
            name,
            "missing required column(s) "
            + ", ".join(repr(c) for c in missing)
            + "; found: "
            + ", ".join(repr(c) for c in header),
            row=header_line,
        )

    ncol = len(header)
    id_col = header.index("track_id")
    time_col = header.index("time")
    policy_col = header.index("policy") if "policy" in seen else -1
    indicator_col = header.index("indicator") if "indicator" in seen else -1
    numeric = [j for j, c in enumerate(header) if _is_numeric_column(c)]
    rows: list[list[str]] = []
    lines: list[int] = []
    for fields in reader:
        if not _blank(fields):
            rows.append(fields)
            lines.append(reader.line_num)
    columns = _fast_columns(rows, ncol, numeric, id_col, time_col, policy_col, indicator_col)
    if columns is None:  # something is wrong: find and name it, row by row
        columns = _checked_columns(name, header, rows, lines, numeric, id_col, time_col,
                                   policy_col, indicator_col)  # fmt: skip
    floats, texts = columns
    arrays: dict[str, NDArray[Any]] = {
        c: floats[j] if j in floats else texts[j] for j, c in enumerate(header)
    }
    tracks = Tracks(
        track_id=arrays.pop("track_id"),
        time=arrays.pop("time"),
        x=arrays.pop("x"),
        y=arrays.pop("y"),
        heading=arrays.pop("heading"),
        speed=arrays.pop("speed", None),
        yaw_rate=arrays.pop("yaw_rate", None),
        lane_id=arrays.pop("lane_id", None),
        policy=arrays.pop("policy", None),
        indicator=arrays.pop("indicator", None),
        extra=arrays,
    )
    try:
        check_time_structure(tracks)
    except TimeStructureError as err:
        raise TrackFileError(name, err.reason, row=lines[err.index], column="time") from None
    return tracks


def _fast_columns(
    rows: list[list[str]],
    ncol: int,
    numeric: list[int],
    id_col: int,
    time_col: int,
    policy_col: int,
    indicator_col: int,
) -> tuple[dict[int, NDArray[np.float64]], dict[int, NDArray[np.str_]]] | None:
    """The columns of a valid table by whole-column conversions; None if anything is off.

    Checks what :func:`_checked_columns` checks (field counts, finite numbers, non-empty
    track ids, known policies and indicators, time increasing within each track), but a
    column at a time, so a valid file of 70,000 rows reads in a fraction of the row-by-row
    time; on any failure the row-by-row pass finds and names it.
    """
    if any(len(f) != ncol for f in rows):
        return None
    cols: list[tuple[str, ...]] = list(zip(*rows, strict=True)) if rows else [()] * ncol
    floats: dict[int, NDArray[np.float64]] = {}
    try:
        for j in numeric:
            floats[j] = np.array(cols[j], dtype=np.float64).reshape(len(rows))
    except ValueError:
        return None
    if not all(np.all(np.isfinite(v)) for v in floats.values()):
        return None
    texts = {j: np.array(cols[j], dtype=np.str_).reshape(len(rows))
             for j in range(ncol) if j not in floats}  # fmt: skip
    ids = texts[id_col]
    if np.any(ids == ""):
        return None
    if policy_col >= 0:
        pol = np.char.strip(texts[policy_col])
        if not np.all(np.isin(pol, POLICIES)):
            return None
        texts[policy_col] = pol
    if indicator_col >= 0:
        ind = np.char.strip(texts[indicator_col])
        if not np.all(np.isin(ind, INDICATORS)):
            return None
        texts[indicator_col] = ind
    if len(rows) > 1:
        order = np.lexsort((np.arange(len(rows)), ids))  # by track, then file order
        same = ids[order][1:] == ids[order][:-1]
        if np.any(same & (np.diff(floats[time_col][order]) <= 0)):
            return None
    return floats, texts


def _checked_columns(
    name: str,
    header: list[str],
    rows: list[list[str]],
    lines: list[int],
    numeric: list[int],
    id_col: int,
    time_col: int,
    policy_col: int,
    indicator_col: int,
) -> tuple[dict[int, NDArray[np.float64]], dict[int, NDArray[np.str_]]]:
    """The columns, row by row, raising a :class:`TrackFileError` at the first bad value."""
    ncol = len(header)
    floats: dict[int, list[float]] = {j: [] for j in numeric}
    texts: dict[int, list[str]] = {j: [] for j in range(ncol) if j not in floats}
    last: dict[str, tuple[float, int]] = {}
    for fields, line in zip(rows, lines, strict=True):
        if len(fields) != ncol:
            raise TrackFileError(
                name, f"expected {ncol} fields as in the header, found {len(fields)}", row=line
            )
        for j in numeric:
            text = fields[j]
            if not text.strip():
                raise TrackFileError(name, "empty value", row=line, column=header[j])
            try:
                value = float(text)
            except ValueError:
                raise TrackFileError(
                    name, f"not a number: {_show(text)}", row=line, column=header[j]
                ) from None
            if not math.isfinite(value):
                raise TrackFileError(
                    name, f"not a finite number: {_show(text)}", row=line, column=header[j]
                )
            floats[j].append(value)
        tid = fields[id_col]
        if not tid:
            raise TrackFileError(name, "empty track_id", row=line, column="track_id")
        if policy_col >= 0:
            pol = fields[policy_col].strip()
            if pol not in POLICIES:
                raise TrackFileError(
                    name,
                    f"unknown policy {_show(fields[policy_col])}; expected 'lane_keep' or 'merge'",
                    row=line,
                    column="policy",
                )
            fields[policy_col] = pol
        if indicator_col >= 0:
            ind = fields[indicator_col].strip()
            if ind not in INDICATORS:
                raise TrackFileError(
                    name,
                    f"unknown indicator {_show(fields[indicator_col])}; expected 'none', "
                    "'right' or 'left'",
                    row=line,
                    column="indicator",
                )
            fields[indicator_col] = ind
        t = floats[time_col][-1]
        prev = last.get(tid)
        if prev is not None and t <= prev[0]:
            raise TrackFileError(
                name,
                f"time not increasing in track {tid!r}: {t:.9g} s after {prev[0]:.9g} s "
                f"(line {prev[1]})",
                row=line,
                column="time",
            )
        last[tid] = (t, line)
        for j, values in texts.items():
            values.append(fields[j])
    return (
        {j: np.array(v, dtype=np.float64) for j, v in floats.items()},
        {j: np.array(v, dtype=np.str_) for j, v in texts.items()},
    )


# --------------------------------------------------------------------------- writing


def _current_umask() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def check_writable(path: StrPath) -> None:
    """Check, before any expensive work, that a file can be written at ``path``.

    Creates nothing. Existing regular files may be overwritten; existing non-regular files
    (``/dev/null``, a FIFO) are accepted and written directly.

    Raises:
        OutputPathError: The path is empty or a directory, its directory does not exist
            or is not a directory or not writable, or the file exists and is read-only.
    """
    name = os.fspath(path)
    if not name:
        raise OutputPathError(name, "the path is empty")
    if os.path.isdir(name):
        raise OutputPathError(name, "it is a directory")
    real = os.path.realpath(name)
    parent = os.path.dirname(name) or "."
    real_parent = os.path.dirname(real) or "."
    if not os.path.exists(real_parent):
        raise OutputPathError(name, f"directory {parent!r} does not exist")
    if not os.path.isdir(real_parent):
        raise OutputPathError(name, f"{parent!r} is not a directory")
    if os.path.exists(real):
        if not os.access(real, os.W_OK):
            raise OutputPathError(name, "the file exists and is not writable")
        if not os.path.isfile(real):
            return
    if not os.access(real_parent, os.W_OK | os.X_OK):
        raise OutputPathError(name, f"directory {parent!r} is not writable")


@contextlib.contextmanager
def _atomic(path: StrPath, mode: str) -> Iterator[IO[Any]]:
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    check_writable(path)
    real = os.path.realpath(os.fspath(path))
    if os.path.exists(real) and not os.path.isfile(real):
        # A device or FIFO (/dev/null, /dev/stdout): nothing to replace; write through.
        direct: IO[Any]
        if mode == "w":
            direct = open(real, "w", encoding="utf-8", newline="")
        else:
            direct = open(real, "wb")
        with direct:
            yield direct
        return
    directory = os.path.dirname(real) or "."
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{os.path.basename(real)}.", suffix=".tmp")
    try:
        if hasattr(os, "fchmod"):
            if os.path.exists(real):
                os.fchmod(fd, os.stat(real).st_mode & 0o7777)
            else:
                os.fchmod(fd, 0o666 & ~_current_umask())
        handle: IO[Any]
        if mode == "w":
            handle = os.fdopen(fd, "w", encoding="utf-8", newline="")
        else:
            handle = os.fdopen(fd, "wb")
        fd = -1  # owned by handle now
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, real)
    except BaseException:
        if fd >= 0:
            os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@overload
def atomic_output(path: StrPath, mode: Literal["w"] = "w") -> AbstractContextManager[TextIO]: ...
@overload
def atomic_output(path: StrPath, mode: Literal["wb"]) -> AbstractContextManager[BinaryIO]: ...
def atomic_output(path: StrPath, mode: str = "w") -> AbstractContextManager[IO[Any]]:
    """Open an output file so that it appears complete or not at all.

    Writes go to a temporary file in the same directory, which replaces ``path``
    (``os.replace``) when the ``with`` block ends normally; on any exception the temporary
    file is removed and an existing file at ``path`` is left untouched. The new file gets
    the old file's permissions, or the usual ones (0o666 minus umask). Symbolic links are
    followed (the link's target is replaced); devices such as ``/dev/null`` are written
    directly. :func:`check_writable` runs first.

    Args:
        path: The output file.
        mode: ``"w"`` for UTF-8 text (newlines written as given), ``"wb"`` for bytes.

    Returns:
        A context manager yielding the open handle.

    Raises:
        OutputPathError: From :func:`check_writable`, on entering the ``with`` block.
        ValueError: An unknown mode.
    """
    return _atomic(path, mode)


def atomic_write_text(path: StrPath, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically, see :func:`atomic_output`."""
    with atomic_output(path, "w") as handle:
        handle.write(text)


def _format_column(name: str, arr: NDArray[Any], fmt: str | None) -> list[str]:
    kind = arr.dtype.kind
    if kind == "f":
        finite = np.isfinite(arr)
        if not np.all(finite):
            i = int(np.argmax(~finite))
            raise ValueError(f"cannot write column {name!r}: row {i} is {arr[i]}, not finite")
        form = fmt if fmt is not None else _EXTRA_FLOAT_FORMAT
        return [form % v for v in arr.tolist()]
    if kind == "b":
        return ["1" if v else "0" for v in arr.tolist()]
    return [str(v) for v in arr.tolist()]


def _indicator_names(codes: NDArray[np.int8]) -> list[str]:
    names = np.array(INDICATORS)
    return names[codes.astype(np.intp)].tolist()  # type: ignore[no-any-return]


def write_tracks(
    tracks: Tracks, path: StrPath, float_format: Mapping[str, str] | None = None
) -> None:
    r"""Write a trajectory table as CSV, atomically and deterministically.

    Columns in :meth:`Tracks.columns` order. Numeric columns use
    :data:`DEFAULT_FLOAT_FORMATS` (``time %.6f``, ``x y %.4f``, ``heading %.6f``,
    ``speed %.4f``, ``yaw_rate %.6f``; other float columns such as ``std_*`` ``%.6f``), so
    the same table always gives byte-identical files; ``indicator`` codes as their names
    (``none``, ``right``, ``left``). Lines end with ``\n``.

    Args:
        tracks: The table.
        path: Output CSV file; see :func:`atomic_output` for what happens on failure.
        float_format: printf-style formats overriding the defaults, by column name (each
            must be a float column of ``tracks``).

    Raises:
        ValueError: A non-finite number in the table, or a bad ``float_format``.
        OutputPathError: ``path`` cannot be written.
    """
    columns = tracks.columns()
    formats = dict(DEFAULT_FLOAT_FORMATS)
    for col, fmt in (float_format or {}).items():
        if col not in columns or tracks.column(col).dtype.kind != "f":
            raise ValueError(f"float_format names {col!r}, which is not a float column")
        try:
            fmt % 1.0
        except (TypeError, ValueError):
            raise ValueError(f"float_format for {col!r} is not a float format: {fmt!r}") from None
        formats[col] = fmt
    check_writable(path)
    cells = [
        _indicator_names(tracks.column(c))
        if c == "indicator"
        else _format_column(c, tracks.column(c), formats.get(c))
        for c in columns
    ]
    with atomic_output(path, "w") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(columns)
        writer.writerows(zip(*cells, strict=True))


# --------------------------------------------------------------------------- angles and noise


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: ArrayLike) -> FloatArray: ...
def wrap_angle(a: ArrayLike) -> float | FloatArray:
    """Wrap angles (rad) to (-pi, pi].

    Angles already in (-pi, pi] are returned unchanged (bit for bit); exactly -pi maps to
    pi; NaN and +-inf give NaN.

    Args:
        a: An angle (float) or an array of angles of any shape, rad.

    Returns:
        A float for a scalar input, otherwise a float64 array of the same shape, rad.
    """
    arr = np.asarray(a, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        wrapped = np.mod(arr + np.pi, 2.0 * np.pi) - np.pi
        wrapped = np.where(wrapped <= -np.pi, wrapped + 2.0 * np.pi, wrapped)
        inside = (arr > -np.pi) & (arr <= np.pi)
    out: FloatArray = np.where(inside, arr, wrapped)
    if np.ndim(a) == 0 and not isinstance(a, np.ndarray):
        return float(out)
    return out


def _check_std(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return value


def noisify(
    tracks: Tracks,
    xy_std: float = 0.5,
    heading_std: float = 0.5,
    *,
    rng: np.random.Generator,
    indicator_model: IndicatorModel | None = None,
) -> Tracks:
    """Add the paper's measurement noise (eq. 14) to positions and headings.

    Each row gets independent zero-mean Gaussian noise ``[n_x, n_y, n_theta]``: std
    ``xy_std`` (m) on x and on y, ``heading_std`` (rad) on heading, and the noisy heading is
    wrapped to (-pi, pi]. The paper writes ``cov(n) = diag(sigma)`` with
    ``sigma = (0.5)^2``: a variance of 0.25, i.e. a std of 0.5 m and 0.5 rad, the defaults.

    Noise is drawn from ``rng`` only, as one (N, 3) standard-normal block in row order
    (row i gets ``[n_x, n_y, n_theta]``), so a seed gives the same result whatever the
    track layout. Ground-truth and extra columns (speed, yaw_rate, lane_id, policy, ...)
    are kept unchanged.

    With ``indicator_model``, the ``indicator`` column becomes what a sensor reports
    (:func:`predictor.indicators.sense`): each track's driver complies (signals at all)
    with probability ``compliance``, drawn once per track id, so every row of a
    non-complying driver is ``none``; then each row's lit indicator is missed with
    ``miss_rate`` and a dark one reported lit (right or left) with ``false_rate``. These
    draws come after the position noise (one per track in order of first appearance, then
    :func:`~predictor.indicators.sense` over the rows in row order), so positions are the
    same with or without the model. Without a model the column is copied unchanged: the
    ground truth stays the ground truth unless a sensing model is asked for.

    Args:
        tracks: The clean table, N rows.
        xy_std: Std of the position noise, m; finite, >= 0.
        heading_std: Std of the heading noise, rad; finite, >= 0.
        rng: The random generator.
        indicator_model: How indicators are sensed, or None to keep them.

    Returns:
        A new table with noisy x, y (m) and heading (rad), and sensed indicators.

    Raises:
        ValueError: A negative or non-finite std, or an ``indicator_model`` for a table
            without the ``indicator`` column.
        TypeError: ``rng`` is not a ``numpy.random.Generator``, or ``indicator_model`` is
            not an :class:`~predictor.indicators.IndicatorModel`.
    """
    xy_std = _check_std("xy_std", xy_std)
    heading_std = _check_std("heading_std", heading_std)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if indicator_model is not None:
        if not isinstance(indicator_model, IndicatorModel):
            raise TypeError(
                "indicator_model must be a predictor.indicators.IndicatorModel, got "
                f"{type(indicator_model).__name__}"
            )
        if tracks.indicator is None:
            raise ValueError(
                "an indicator model needs the indicator column, which this table lacks "
                "(roundabout record --indicator writes it)"
            )
    noise = rng.standard_normal((len(tracks), 3))
    indicator = tracks.indicator
    if indicator_model is not None and indicator is not None:
        indicator = sense_indicators(tracks.track_id, indicator, indicator_model, rng)
    return tracks.replace(
        x=tracks.x + xy_std * noise[:, 0],
        y=tracks.y + xy_std * noise[:, 1],
        heading=wrap_angle(tracks.heading + heading_std * noise[:, 2]),
        indicator=indicator,
    )


def sense_indicators(
    track_id: ArrayLike,
    indicator: NDArray[np.int8],
    model: IndicatorModel,
    rng: np.random.Generator,
) -> NDArray[np.int8]:
    """What a sensor reports of the true ``indicator`` codes of rows of ``track_id``.

    Compliance is drawn once per track id (``rng.random`` per distinct id, in order of
    first appearance: a driver complies when it is below ``model.compliance``), then
    :func:`predictor.indicators.sense` draws the detections of all rows.

    Args:
        track_id: (N,) track id of each row.
        indicator: (N,) int8 true codes.
        model: Compliance and detection rates.
        rng: The random generator.

    Returns:
        (N,) int8 sensed codes.
    """
    ids = np.asarray(track_id, dtype=np.str_)
    _, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # distinct ids in order of first appearance
    draws = np.empty(len(first))
    draws[order] = rng.random(len(first))
    complies = draws[inverse.reshape(-1)] < model.compliance
    return sense(indicator, complies, model, rng)


def perturb_process(
    tracks: Tracks,
    accel_std: float = 0.1,
    yaw_accel_std: float = 0.1,
    *,
    rng: np.random.Generator,
) -> Tracks:
    """Add the paper's process noise (eq. 13) to clean trajectories.

    The paper perturbs the clean trajectory with white noise on the velocity and the
    angular velocity, ``[v_a, v_w] ~ N(0, diag(0.01, 0.01))``: variances 0.01, i.e. std
    0.1 m/s^2 and 0.1 rad/s^2 (the defaults). Each row's state gets the noise terms of
    eq. 10, ``G(theta) [v_a, v_w]`` with ``G`` of eq. 11: ``dt^2/2 cos(theta) v_a`` on x,
    ``dt^2/2 sin(theta) v_a`` on y, ``dt^2/2 v_w`` on the heading, ``dt v_a`` on the speed
    and ``dt v_w`` on the yaw rate, independently per row (white).

    Why not integrate the noise along the track (a random walk)? With these variances a
    yaw-rate random walk drifts the heading by about 3 rad over a 30 s passage at 10 Hz
    (measured on the paper scenario), so the perturbed car would leave the road, which the
    paper's figures do not show. White per-row perturbation is what eq. 10 adds in one
    step, and it stays on the road.

    Args:
        tracks: Clean tracks (rows of a track in time order).
        accel_std: Std of ``v_a``, m/s^2.
        yaw_accel_std: Std of ``v_w``, rad/s^2.
        rng: The random generator (noise drawn as one (N, 2) block in row order).

    Returns:
        The perturbed table: x, y, heading and, where present, speed and yaw_rate.
    """
    accel_std = _check_std("accel_std", accel_std)
    yaw_accel_std = _check_std("yaw_accel_std", yaw_accel_std)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    noise = rng.standard_normal((len(tracks), 2)) * np.array([accel_std, yaw_accel_std])
    dt = tracks.time_step() if len(tracks) > 1 else 0.0
    half = 0.5 * dt * dt
    va, vw = noise[:, 0], noise[:, 1]
    return tracks.replace(
        x=tracks.x + half * np.cos(tracks.heading) * va,
        y=tracks.y + half * np.sin(tracks.heading) * va,
        heading=wrap_angle(tracks.heading + half * vw),
        speed=None if tracks.speed is None else tracks.speed + dt * va,
        yaw_rate=None if tracks.yaw_rate is None else tracks.yaw_rate + dt * vw,
    )
