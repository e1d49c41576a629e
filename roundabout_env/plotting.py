"""Pictures of a roundabout and its tracks (matplotlib, no display needed).

Figures are made with :class:`matplotlib.figure.Figure` and the Agg canvas directly, not
through pyplot, so drawing here never changes the user's matplotlib backend.

:func:`draw_map` draws the lanes of a :class:`~predictor.roadmap.RoadMap` as grey
carriageway with thin centrelines; :func:`draw_tracks` draws tracks coloured by policy,
green for lane keep and red for merge, as the paper's Figures 2 and 5.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from predictor.roadmap import RoadMap
from predictor.tracks import Tracks, atomic_output

POLICY_COLOURS = {"lane_keep": "#2ca02c", "merge": "#d62728"}


def draw_map(ax: Axes, road: RoadMap, *, centrelines: bool = True) -> None:
    """Draw every lane of ``road`` on ``ax`` to scale (equal aspect, metres).

    Set the axis limits first: lane widths are converted to line widths from them.
    """
    ax.set_aspect("equal")
    fig = ax.figure
    width_px = ax.get_window_extent().width
    span = abs(float(np.diff(ax.get_xlim())[0])) or 1.0
    points_per_metre = width_px / span * 72.0 / fig.dpi
    for lane in road.lanes.values():
        ax.plot(
            *lane.shape.T,
            color="#d9d9d9",
            lw=max(lane.width * points_per_metre, 0.5),
            solid_capstyle="butt",
            zorder=1,
        )
    if centrelines:
        for lane in road.lanes.values():
            style = ":" if lane.edge.startswith(":") else "--"
            ax.plot(*lane.shape.T, color="#9f9f9f", lw=0.4, ls=style, zorder=2)
    ax.plot(*road.centre, marker="+", color="#7f7f7f", zorder=2)


def draw_tracks(ax: Axes, tracks: Tracks, *, lw: float = 1.2, alpha: float = 0.8) -> None:
    """Draw each track as a line coloured by its ``policy`` column (grey if absent)."""
    for _, idx in tracks.groups():
        pts = np.column_stack([tracks.x[idx], tracks.y[idx]])
        if len(pts) < 2:
            continue
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        if tracks.policy is not None:
            colours = [POLICY_COLOURS.get(str(p), "#1f77b4") for p in tracks.policy[idx][:-1]]
        else:
            colours = ["#1f77b4"] * len(segs)
        ax.add_collection(
            LineCollection(list(segs), colors=colours, linewidths=lw, alpha=alpha, zorder=3)
        )


def tracks_figure(tracks: Tracks, road: RoadMap, *, title: str = "") -> Figure:
    """A figure of ``road`` with ``tracks`` coloured by policy, zoomed on the roundabout."""
    fig = Figure(figsize=(7.5, 7.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    span = road.ring_radius * 3.2 + 20.0
    ax.set_xlim(road.centre[0] - span, road.centre[0] + span)
    ax.set_ylim(road.centre[1] - span, road.centre[1] + span)
    ax.set_aspect("equal")
    fig.tight_layout()
    draw_map(ax, road)
    draw_tracks(ax, tracks, lw=0.8, alpha=0.6)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    handles = [
        Line2D([], [], color=c, lw=2, label=p.replace("_", " ")) for p, c in POLICY_COLOURS.items()
    ]
    ax.legend(handles=handles, loc="upper right")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def save_figure(fig: Figure, path: str | Path) -> None:
    """Save ``fig`` to ``path`` atomically (no partial file on error)."""
    p = Path(path)
    fmt = p.suffix.lstrip(".").lower() or "png"
    if fmt not in fig.canvas.get_supported_filetypes():
        raise ValueError(f"cannot write a picture as {p.name!r}: unknown format {fmt!r}")
    with atomic_output(p, mode="wb") as handle:
        fig.savefig(handle, format=fmt)
