"""Scoring a policy segmentation against ground-truth labels.

A found merge segment matches a true one when they overlap by at least half of their
union (intersection over union >= 0.5); each true segment matches at most one found one.
Precision, recall and F1 count matched segments. The change-point timing error is the
absolute difference of the start and of the end sample of each matched pair, in seconds.
Online, a true merge is recognised at the first sample from its start on where the
online policy says merge, up to 2 s after the true segment's last sample; the delay is
that sample's time minus the true start. A merge with no such sample is missed online.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

Run = tuple[int, int]  # first and last sample, inclusive


def runs(labels: Sequence[str], policy: str = "merge") -> list[Run]:
    """Maximal runs of ``policy`` in a per-sample label sequence."""
    out: list[Run] = []
    start = None
    for i, lab in enumerate(labels):
        if lab == policy and start is None:
            start = i
        elif lab != policy and start is not None:
            out.append((start, i - 1))
            start = None
    if start is not None:
        out.append((start, len(labels) - 1))
    return out


def _iou(a: Run, b: Run) -> float:
    inter = min(a[1], b[1]) - max(a[0], b[0]) + 1
    union = max(a[1], b[1]) - min(a[0], b[0]) + 1
    return max(inter, 0) / union


@dataclass
class SegmentScore:
    """Running totals over tracks (see the module docstring)."""

    true_segments: int = 0
    found_segments: int = 0
    matched: int = 0
    timing_errors: list[float] = field(default_factory=list)
    online_agree: int = 0
    online_rows: int = 0
    delays: list[float] = field(default_factory=list)
    missed_online: int = 0

    def add(
        self, truth: Sequence[str], found: Sequence[str], online: Sequence[str], dt: float
    ) -> None:
        """Score one track: true, offline-found and online per-sample policies."""
        t_runs, f_runs = runs(truth), runs(found)
        self.true_segments += len(t_runs)
        self.found_segments += len(f_runs)
        used: set[int] = set()
        for tr in t_runs:
            best, best_iou = None, 0.5
            for k, fr in enumerate(f_runs):
                iou = _iou(tr, fr)
                if k not in used and iou >= best_iou:
                    best, best_iou = k, iou
            if best is not None:
                used.add(best)
                self.matched += 1
                fr = f_runs[best]
                self.timing_errors += [abs(fr[0] - tr[0]) * dt, abs(fr[1] - tr[1]) * dt]
        agree = np.asarray(truth) == np.asarray(online)
        self.online_agree += int(np.sum(agree))
        self.online_rows += len(truth)
        for tr in t_runs:
            hits = [i for i in range(tr[0], min(tr[1] + 1 + round(2.0 / dt), len(online)))
                    if online[i] == "merge"]  # fmt: skip
            if hits:
                self.delays.append((hits[0] - tr[0]) * dt)
            else:
                self.missed_online += 1

    @property
    def precision(self) -> float:
        """Matched / found."""
        return self.matched / self.found_segments if self.found_segments else 0.0

    @property
    def recall(self) -> float:
        """Matched / true."""
        return self.matched / self.true_segments if self.true_segments else 0.0

    @property
    def f1(self) -> float:
        """Harmonic mean of precision and recall."""
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0

    def summary(self) -> str:
        """One line of the scores."""
        med = float(np.median(self.timing_errors)) if self.timing_errors else float("nan")
        delay = float(np.mean(self.delays)) if self.delays else float("nan")
        return (
            f"merge segments: F1 {self.f1:.3f} (precision {self.precision:.3f}, recall "
            f"{self.recall:.3f}; {self.matched}/{self.true_segments} true, "
            f"{self.found_segments} found); change-point timing error median {med:.2f} s; "
            f"online agreement {self.online_agree / max(self.online_rows, 1):.3f}; "
            f"merge recognised online after {delay:.2f} s on average "
            f"({self.missed_online} not by 2 s after the merge)"
        )
