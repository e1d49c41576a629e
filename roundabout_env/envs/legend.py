"""The legend of the environment's frames, and the colours of its marks."""

from __future__ import annotations

from typing import Any

EGO_COLOUR, CAR_COLOUR, UNKNOWN_COLOUR = "#1f77b4", "#8c8c8c", "#9467bd"
LABELLED = 3  # the ego's nearest cars whose hypotheses are labelled with their probability


def legend(fig: Any, mode: str) -> None:
    """A legend of every mark of a frame in ``mode``, below the map of ``fig``."""
    from matplotlib.legend_handler import HandlerPatch
    from matplotlib.lines import Line2D
    from matplotlib.patches import Ellipse, Patch

    from roundabout_env.plotting import POLICY_COLOURS

    def ellipse_artist(**kw: Any) -> Ellipse:  # a legend mark drawn as an ellipse
        w, h = kw["width"], kw["height"]
        return Ellipse((0.5 * w - kw["xdescent"], 0.5 * h - kw["ydescent"]), 0.8 * w, 1.4 * h)

    marks: list[Any] = [
        Patch(color=EGO_COLOUR, label="ego; dashed: its route, dotted: sensor range"),
        Patch(color=CAR_COLOUR, alpha=0.75, label="other cars (SUMO's truth)"),
        Line2D([], [], ls="", marker="+", color="#7f7f7f", ms=8, label="ring centre"),
    ]
    if mode == "measured":
        marks.append(Line2D([], [], color=UNKNOWN_COLOUR, lw=2.0,
                            label="measured (policy unknown)"))  # fmt: skip
    else:
        who = "CHAMP" if mode == "predicted" else "true lane policy"
        for pol in ("lane_keep", "merge"):
            marks.append(Line2D([], [], color=POLICY_COLOURS[pol], lw=2.0,
                                label=f"{who}: {pol.replace('_', ' ')}"))  # fmt: skip
    if mode != "truth":
        marks.append(Ellipse((0, 0), 1, 1, fill=False, ec="k", lw=1.6,
                             label="estimate (dot), its 95% position ellipse"))  # fmt: skip
    what = "hypotheses: width, opacity ~ probability"
    if mode != "predicted":
        what = "(constant velocity, 3 s)"
    marks.append(Line2D([], [], color="k", lw=3.0, alpha=0.9, label=f"forecast {what}"))
    if mode == "predicted":
        label = f"probabilities, {LABELLED} nearest cars (at forecast end)"
        marks.append(Line2D([], [], ls="", marker="$0.7$", color="k", ms=14, label=label))
    fig.legend(handles=marks, loc="lower center", ncol=2, fontsize=8.5, frameon=False,
              handler_map={Ellipse: HandlerPatch(patch_func=ellipse_artist)})  # fmt: skip
