"""Frames of the environment (``rgb_array`` arrays, or a ``human`` matplotlib window)."""

from __future__ import annotations

import io
import math
import os
import sys
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from predictor.roadmap import RoadMap
from roundabout_env.envs.legend import CAR_COLOUR, EGO_COLOUR, LABELLED, UNKNOWN_COLOUR, legend
from roundabout_env.envs.perception import Percept
from roundabout_env.envs.route import EgoRoute
from roundabout_env.envs.traffic import EGO
from roundabout_env.envs.ttc import CAR_LENGTH, CAR_WIDTH
from roundabout_env.sumo_adapter import VehicleStates

#: Map size (inches at DPI: 640 x 640 pixels), half the view's width (m), and how far
#: from the view's centre the ego may be (m): the view stays on the ring while the ego is
#: near it and follows the ego on its approach and exit.
SIZE_IN, DPI = 8.0, 80
HALF_VIEW = 50.0
EGO_MARGIN = 38.0
#: Inches above the map (title) and below it (legend): frames are 640 x 760 pixels.
TITLE_IN, LEGEND_IN = 0.45, 1.15


#: Far out on an arm the view widens (up to this half width, m) to show the ego, with
#: ``BEHIND`` m behind it, and, ahead of it, the near side of the ring with ``RING_AHEAD`` m.
MAX_HALF_VIEW, RING_AHEAD, BEHIND = 100.0, 10.0, 12.0


def view(road: RoadMap, ego_xy: NDArray[np.float64] | None) -> tuple[NDArray[np.float64], float]:
    """The view's centre (world m) and half width (m).

    Near the ring: ``HALF_VIEW`` around the ring centre, pulled toward the ego until the
    ego is within ``EGO_MARGIN`` m of the view's centre. Further out (an ego at its start,
    100 m before the ring, say) that view would show only the approach, so it widens to
    take in the ego (with ``BEHIND`` m behind it) and the ring's near side ahead.
    """
    centre = np.asarray(road.centre, dtype=np.float64)
    if ego_xy is None:
        return centre, HALF_VIEW
    d = ego_xy - centre
    gap = float(np.hypot(*d))
    if gap <= EGO_MARGIN:
        return centre, HALF_VIEW
    near = centre + d * (1.0 - EGO_MARGIN / gap)
    span = gap - road.ring_radius + RING_AHEAD + BEHIND  # from behind the ego to the ring
    half = min(MAX_HALF_VIEW, 0.5 * span)
    if half <= HALF_VIEW:
        return near, HALF_VIEW
    toward = -d / gap  # from the ego toward the ring centre
    out: NDArray[np.float64] = ego_xy + toward * (half - BEHIND)
    return out, half


def view_centre(road: RoadMap, ego_xy: NDArray[np.float64] | None) -> NDArray[np.float64]:
    """The view's centre (:func:`view`)."""
    return view(road, ego_xy)[0]


def no_display() -> str | None:
    """Why ``human`` frames cannot be shown on this machine (None: they may be).

    On Linux a window needs an X or Wayland display: ``DISPLAY`` or ``WAYLAND_DISPLAY``.
    (Whether matplotlib's backend can open windows is known only once a figure is made,
    :func:`non_interactive`.)
    """
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return (
            "there is no display (neither DISPLAY nor WAYLAND_DISPLAY is set); "
            "set DISPLAY (ssh -X, or run under xvfb-run) to see a window"
        )
    return None


def non_interactive(fig: Any) -> str | None:
    """Why the pyplot figure ``fig`` is never shown (None: its backend opens windows)."""
    if getattr(type(fig.canvas), "required_interactive_framework", None) is not None:
        return None
    import matplotlib

    return (
        f"matplotlib's backend {matplotlib.get_backend()!r} is non-interactive (it opens no "
        "window); pick an interactive one (MPLBACKEND=TkAgg or QtAgg) on a machine with a display"
    )


def box(xy: NDArray[np.float64], heading: float) -> NDArray[np.float64]:
    """The corners (4, 2) of a car's CAR_LENGTH x CAR_WIDTH box, m."""
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = CAR_LENGTH / 2.0, CAR_WIDTH / 2.0
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    out: NDArray[np.float64] = xy + local @ np.array([[c, s], [-s, c]])
    return out


class Renderer:
    """Draws lanes, SUMO's cars, the ego and its route, and what the ego perceives.

    The title gives the scenario, the mode and the episode time (s since reset); the view,
    84 m wide, shows the ring while the ego is near it and follows the ego elsewhere. The
    perceived cars (``measured``, ``predicted``) are marked at their estimates with their
    95% position ellipse; each car's forecast hypotheses are drawn with line width
    and opacity growing with their probability, and those of the ego's nearest cars are
    labelled with it. Colours: CHAMP's lane keep / merge (``predicted``), the lane's
    ground truth (``truth``), unknown (``measured``).
    """

    def __init__(
        self,
        road: RoadMap | None,
        scenario: str,
        mode: str,
        render_mode: str | None,
        fps: float,
        sensor_range: float,
    ) -> None:
        self.road, self.scenario, self.mode = road, scenario, mode
        self.sensor_range = sensor_range
        self.render_mode, self.fps = render_mode, fps
        self.window: Any = None  # the pyplot figure of render_mode "human"
        #: The last frame's map limits (x0, x1, y0, y1), world m; None before the first.
        self.limits: tuple[float, float, float, float] | None = None
        #: Why ``human`` frames are not shown (None: they are, one every 1 / ``fps`` s).
        self.unseen: str | None = None
        if render_mode == "human":
            self._cannot_show(no_display())

    def _cannot_show(self, why: str | None) -> None:
        """Warn (once) that ``human`` frames cannot be shown, and stop waiting on them."""
        if why is None or self.unseen is not None:
            return
        self.unseen = why
        warnings.warn(
            f"render_mode='human' cannot show frames here: {why}. Frames are drawn into a "
            "figure nobody sees, without waiting between them. To watch episodes headless, "
            "use render_mode='rgb_array' with gymnasium.wrappers.RecordVideo.",
            UserWarning,
            stacklevel=3,
        )

    def render(
        self,
        states: VehicleStates | None,
        percept: Percept | None,
        route: EgoRoute | None,
        episode_time: float,
    ) -> NDArray[np.uint8] | None:
        """An (H, W, 3) uint8 frame (``rgb_array``), or draw the window (``human``).

        ``human`` shows the window and waits 1 / ``fps`` s; where it cannot be shown (no
        display, a non-interactive matplotlib backend) it warns once and does not wait.
        """
        if self.render_mode == "human":
            import matplotlib.pyplot as plt

            if self.window is None or not plt.fignum_exists(self.window.number):
                self.window = plt.figure(figsize=(SIZE_IN, SIZE_IN + TITLE_IN + LEGEND_IN), dpi=DPI)
                self._cannot_show(non_interactive(self.window))
            self.window.clf()
            self.draw(self.window, states, percept, route, episode_time)
            if self.unseen is None:
                plt.pause(1.0 / self.fps)
            return None
        from roundabout_env.plotting import new_figure

        fig = new_figure(SIZE_IN, SIZE_IN + TITLE_IN + LEGEND_IN, dpi=DPI)
        self.draw(fig, states, percept, route, episode_time)
        buf = io.BytesIO()
        fig.savefig(buf, format="rgba", dpi=fig.dpi)
        width, height = fig.canvas.get_width_height()
        rgba = np.frombuffer(buf.getvalue(), dtype=np.uint8).reshape(height, width, 4)
        out: NDArray[np.uint8] = rgba[..., :3].copy()
        return out

    def close(self) -> None:
        """Close the ``human`` window."""
        if self.window is not None:
            import matplotlib.pyplot as plt

            plt.close(self.window)
            self.window = None

    def colour(self, merge_probability: float) -> str:
        """A perceived car's colour by its merge probability and the mode."""
        from roundabout_env.plotting import POLICY_COLOURS

        if self.mode == "measured":
            return UNKNOWN_COLOUR
        return POLICY_COLOURS["merge" if merge_probability > 0.5 else "lane_keep"]

    def draw(
        self,
        fig: Any,
        states: VehicleStates | None,
        percept: Percept | None,
        route: EgoRoute | None,
        episode_time: float,
    ) -> None:
        """Draw one frame into the matplotlib figure ``fig``."""
        if self.road is None:
            raise RuntimeError("no roundabout to draw yet: call reset() first")
        from matplotlib.patches import Circle, Polygon

        from roundabout_env.plotting import draw_map

        height = SIZE_IN + TITLE_IN + LEGEND_IN
        ax = fig.add_axes((0.0, LEGEND_IN / height, 1.0, SIZE_IN / height))
        ax.set_axis_off()
        ego = None
        if states is not None and EGO in states.ids:
            ego = states.xy[states.index(EGO)]
        (cx, cy), half = view(self.road, ego)
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        draw_map(ax, self.road, centrelines=False)
        fig.suptitle(f"{self.scenario}, {self.mode} observations: episode t = {episode_time:.1f} s",
                     y=1.0 - 0.08 / height, va="top", fontsize=13)  # fmt: skip
        if route is not None:
            ax.plot(*route.xy.T, color=EGO_COLOUR, lw=1.0, ls="--", alpha=0.6, zorder=2)
        if ego is not None:
            ax.add_patch(Circle(tuple(ego), self.sensor_range, fill=False, ls=":", lw=1.0,
                                color=EGO_COLOUR, alpha=0.7, zorder=2))  # fmt: skip
        if states is not None:
            for i, vid in enumerate(states.ids):
                mine = vid == EGO
                ax.add_patch(Polygon(box(states.xy[i], float(states.heading[i])), closed=True,
                                     zorder=5 if mine else 3, alpha=1.0 if mine else 0.75,
                                     color=EGO_COLOUR if mine else CAR_COLOUR))  # fmt: skip
        if percept is not None:
            self._perceived(ax, percept, ego)
        self._scale_bar(ax)
        legend(fig, self.mode)
        self.limits = (*ax.get_xlim(), *ax.get_ylim())

    def _perceived(self, ax: Any, percept: Percept, ego: Any) -> None:
        from roundabout_env.plotting import covariance_ellipse

        scene = percept.scene
        placed: list[tuple[float, float, float]] = []  # label centre x, y and half width, m
        near: set[int] = set()
        if ego is not None and len(scene.ids):
            near = set(np.argsort(np.hypot(*(scene.xy - ego).T))[:LABELLED].tolist())
        for i in range(len(scene.ids)):
            colour = self.colour(float(scene.merge_probability[i]))
            if self.mode != "truth":  # the estimate and its 95% ellipse
                ax.plot(*scene.xy[i], ".", color=colour, ms=4, zorder=6)
                ax.add_patch(covariance_ellipse(scene.xy[i], percept.xy_cov[i], colour, lw=1.6))
                ax.patches[-1].set_zorder(6)
            labels: list[tuple[NDArray[np.float64], list[float]]] = []
            for _name, p, mean in scene.hypotheses[i]:
                path = np.vstack([scene.xy[i], mean])
                ax.plot(*path.T, color=colour, alpha=0.25 + 0.75 * p, lw=0.5 + 3.0 * p, zorder=4)
                for end, ps in labels:  # hypotheses ending together share one label
                    if np.hypot(*(end - mean[-1])) < 4.0:
                        ps.append(p)
                        break
                else:
                    labels.append((mean[-1], [p]))
            if i in near and len(scene.hypotheses[i]) > 1:
                for end, ps in labels:
                    text = " / ".join(f"{p:.2f}" for p in ps if p >= 0.005)  # no "0.00"
                    if not text:
                        continue
                    x, y, half = float(end[0]), float(end[1]), 0.45 * len(text) + 0.5
                    while any(abs(x - u) < half + h and abs(y - v) < 2.6 for u, v, h in placed):
                        y += 2.6  # stack labels that would overlap
                    placed.append((x, y, half))
                    ax.text(x, y, text, fontsize=8, color=colour,
                            ha="center", va="bottom", clip_on=True, zorder=7,
                            bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none",
                                  "alpha": 0.75})  # fmt: skip

    def _scale_bar(self, ax: Any) -> None:
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        bx, by = x1 - 0.04 * (x1 - x0) - 20.0, y0 + 0.04 * (y1 - y0)
        ax.plot([bx, bx + 20.0], [by, by], color="k", lw=3, solid_capstyle="butt", zorder=7)
        ax.text(bx + 10.0, by + 0.012 * (y1 - y0), "20 m", ha="center", va="bottom",
                fontsize=10, zorder=7)  # fmt: skip
