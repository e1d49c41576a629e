"""CHAMP change-point detection of each car's policy (paper eqs. 31-39, 44-46).

The online Viterbi recursion of Niekum et al. (CHAMP, 2014) after Fearnhead and Liu:
with ``j`` the last change point before ``t`` (the segment is ``j+1..t``) and ``pi`` its
policy,

    P_t(j, pi)  = (1 - G(t - j - 1)) L(j, t, pi) P(pi) P_j^MAP                    (eq. 38)
    P_t^MAP     = max_{j, pi} g(t - j) / (1 - G(t - j - 1)) P_t(j, pi)             (eq. 39)

where ``L`` is the policy evidence of the segment, the maximised likelihood of eqs. 44-45
with the BIC penalty of eq. 35 (``log L - k/2 log n``), and ``g``, ``G`` the density and
distribution of the segment length: a Gaussian truncated below at a minimum length (eqs.
32-33). Everything is in log space.

Units of the segment-length prior. The paper gives mean 50 and minimum 25 samples, at a
sampling rate it does not state; at 10 Hz that would forbid the merges, which last about
1.0-2.5 s (10-25 samples) on the shipped scenarios. Here the prior is set in seconds and
converted with the data's time step. Defaults: minimum 0.5 s (shorter than any merge),
and a broad Gaussian, mean 20 s and std 30 s, because one prior serves both policies and
lane-keep segments on an approach last 10-30 s: with mean 3 s and std 4 s the prior split
long approaches and moved merges earlier (clean-track merge F1 0.93 instead of 1.00 on
50 passages of the paper scenario, ``scripts/evaluate_champ.py``).

Cost per step is bounded: candidate change points ("particles") are pruned to those within
``prune_nats`` of the best and at most ``max_particles``, and each particle's policies
are simulated and scored incrementally (:class:`~predictor.policies.PolicyFit`), so a step
costs O(max_particles) whatever the track's length.

:class:`OnlineChamp` takes one observation at a time and reports the current policy and
its posterior probability; :func:`segment_track` runs it over a whole track and recovers
the MAP change points and segment policies by backtracking the Viterbi path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from predictor.policies import POLICY_K, POLICY_NAMES, PolicyFit, PolicyLibrary, PolicyParams
from predictor.roadmap import RoadMap
from predictor.validation import require_positive

FloatArray = NDArray[np.float64]
NEG_INF = -math.inf


class SegmentationError(ValueError):
    """A track cannot be segmented (too short, bad values)."""


@dataclass(frozen=True)
class ChampParams:
    """Segment-length prior and pruning.

    Attributes:
        mean_length: Mean of the Gaussian segment-length prior, s.
        std_length: Its standard deviation, s.
        min_length: Truncation: no segment shorter than this, s.
        max_particles: Most candidate change points kept per step.
        prune_nats: Candidates more than this below the best (log) are dropped.
        policy_prior: Prior probability of each policy (same order as POLICY_NAMES).
        stop_speed: Samples slower than this (m/s) are left out of the recursion and
            belong to the segment of the moving sample before them. A standing car fits
            every policy equally, so without this a car waiting at the yield line got a
            merge segment covering its whole wait (measured on the paper scenario).
    """

    mean_length: float = 20.0
    std_length: float = 30.0
    min_length: float = 0.5
    max_particles: int = 30
    prune_nats: float = 30.0
    policy_prior: tuple[float, ...] = (0.5, 0.5)
    stop_speed: float = 0.3

    def __post_init__(self) -> None:
        require_positive(self, "mean_length", "std_length", "min_length", "prune_nats")
        if not (math.isfinite(self.stop_speed) and self.stop_speed >= 0):
            raise ValueError(f"ChampParams.stop_speed must be >= 0 m/s, got {self.stop_speed!r}")
        if not isinstance(self.max_particles, int) or self.max_particles < 2:
            raise ValueError(
                f"ChampParams.max_particles must be an int >= 2, got {self.max_particles!r}"
            )
        if len(self.policy_prior) != len(POLICY_NAMES) or abs(sum(self.policy_prior) - 1) > 1e-9:
            raise ValueError(
                f"ChampParams.policy_prior needs {len(POLICY_NAMES)} probabilities summing to 1"
            )


class LengthPrior:
    """Truncated-Gaussian segment-length prior in samples (eqs. 32-33).

    ``log_g(n)`` is the log probability that a segment has exactly ``n`` samples and
    ``log_survival(n)`` = log(1 - G(n)) that it has more than ``n``.
    """

    def __init__(self, params: ChampParams, dt: float) -> None:
        self._mu, self._sd = params.mean_length / dt, params.std_length / dt
        self.min_n = max(1, round(params.min_length / dt))
        lo = self.min_n - 0.5
        self._z = self._sf(lo)  # mass above the truncation
        self._lo = lo
        self._cache_g: dict[int, float] = {}
        self._cache_s: dict[int, float] = {}

    def _sf(self, n: float) -> float:
        """P(Gaussian length > n), without scipy's per-call overhead."""
        return 0.5 * math.erfc((n - self._mu) / (self._sd * math.sqrt(2.0)))

    def log_g(self, n: int) -> float:
        """Log P(length == n samples)."""
        if n < self.min_n:
            return NEG_INF
        got = self._cache_g.get(n)
        if got is None:
            p = (self._sf(max(n - 0.5, self._lo)) - self._sf(n + 0.5)) / self._z
            got = math.log(p) if p > 0 else -745.0
            self._cache_g[n] = got
        return got

    def log_survival(self, n: int) -> float:
        """Log P(length > n samples) = log(1 - G(n))."""
        if n < self.min_n:
            return 0.0
        got = self._cache_s.get(n)
        if got is None:
            p = self._sf(n + 0.5) / self._z
            got = math.log(p) if p > 0 else -745.0
            self._cache_s[n] = got
        return got


@dataclass
class _Particle:
    start: int  # first sample of the segment
    prev_map: float  # log P^MAP of the sample before the segment
    fits: dict[str, PolicyFit | None] = field(default_factory=dict)
    value: dict[str, float] = field(default_factory=dict)  # log P_t(j, pi)


@dataclass(frozen=True)
class Segment:
    """One segment of a track: samples ``start..end`` (inclusive) under ``policy``."""

    start: int
    end: int
    policy: str


class OnlineChamp:
    """Online CHAMP for one track.

    Args:
        library: Reference paths on the road map.
        dt: Sample period, s.
        params: Prior and pruning.
    """

    def __init__(
        self, library: PolicyLibrary, dt: float, params: ChampParams | None = None
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.library = library
        self.dt = dt
        self.params = params or ChampParams()
        self.prior = LengthPrior(self.params, dt)
        priors = zip(POLICY_NAMES, self.params.policy_prior, strict=True)
        self._log_ppi = {p: math.log(w) if w > 0 else NEG_INF for p, w in priors}
        self._particles: list[_Particle] = []
        self._t = -1
        self._map: list[float] = []  # log P_t^MAP per step of the recursion
        self._back: list[tuple[int, str]] = []  # argmax (segment start, policy) per step
        self._step_of: list[int] = []  # recursion step of every sample taken

    @property
    def samples(self) -> int:
        """Observations taken so far."""
        return len(self._step_of)

    @property
    def particles(self) -> int:
        """Candidate change points currently kept."""
        return len(self._particles)

    def update(self, xy: FloatArray, heading: float, speed: float) -> tuple[str, float]:
        """Take the next observation; return the current policy and its probability.

        Args:
            xy: (2,) position, m.
            heading: rad.
            speed: m/s (drives the policies' simulations).
        """
        if not (np.all(np.isfinite(xy)) and math.isfinite(heading) and math.isfinite(speed)):
            raise SegmentationError(f"non-finite observation at sample {self.samples}")
        if speed < self.params.stop_speed and self._t >= 0:
            self._step_of.append(self._t)  # standing: no new evidence about the policy
            return self.current()
        self._t += 1
        self._step_of.append(self._t)
        t = self._t
        prev_map = self._map[-1] if self._map else 0.0
        xy = np.asarray(xy, dtype=np.float64)
        # a new segment may start here
        paths = self.library.paths(xy, heading)
        prm = self.library.params
        fits: dict[str, PolicyFit | None] = {
            p: (PolicyFit(path, prm, float(xy[0]), float(xy[1]), float(heading)) if path else None)
            for p, path in paths.items()
        }
        self._particles.append(_Particle(t, prev_map, fits))
        best_map, best_arg = NEG_INF, (t, POLICY_NAMES[0])
        for part in self._particles:
            n = t - part.start + 1
            log_surv = self.prior.log_survival(n - 1)
            log_g = self.prior.log_g(n)
            for pol in POLICY_NAMES:
                fit = part.fits.get(pol)
                if fit is None:
                    part.value[pol] = NEG_INF
                    continue
                fit.add(xy, heading, speed, self.dt)
                evidence = fit.log_likelihood() - 0.5 * POLICY_K[pol] * math.log(n)
                base = evidence + self._log_ppi[pol] + part.prev_map
                part.value[pol] = log_surv + base
                cand = log_g + base
                if cand > best_map:
                    best_map, best_arg = cand, (part.start, pol)
        self._map.append(best_map)
        self._back.append(best_arg)
        self._prune()
        return self.current()

    def current(self) -> tuple[str, float]:
        """Policy of the most probable current segment, and its posterior probability."""
        if not self._particles:
            raise SegmentationError("no observation yet")
        totals = {}
        for pol in POLICY_NAMES:
            vals = [p.value.get(pol, NEG_INF) for p in self._particles]
            m = max(vals)
            totals[pol] = (
                m + math.log(sum(math.exp(v - m) for v in vals)) if m > NEG_INF else NEG_INF
            )
        top = max(totals.values())
        norm = sum(math.exp(v - top) for v in totals.values() if v > NEG_INF)
        pol = max(totals, key=lambda k: totals[k])
        return pol, 1.0 / norm

    def _prune(self) -> None:
        prm = self.params
        parts = self._particles
        score = [max(p.value.values()) for p in parts]
        best = max(score)
        keep = [p for p, s in zip(parts, score, strict=True) if s >= best - prm.prune_nats]
        if len(keep) > prm.max_particles:
            keep.sort(key=lambda p: max(p.value.values()), reverse=True)
            keep = keep[: prm.max_particles]
        self._particles = keep

    def segments(self) -> list[Segment]:
        """MAP segmentation of the samples so far (Viterbi backtracking)."""
        if not self._particles:
            return []
        best, arg = NEG_INF, (0, POLICY_NAMES[0])
        for part in self._particles:  # the last segment is still open: survival prior
            for pol, val in part.value.items():
                if val > best:
                    best, arg = val, (part.start, pol)
        steps = [Segment(arg[0], self._t, arg[1])]
        start = arg[0]
        while start > 0:
            prev_start, pol = self._back[start - 1]
            steps.append(Segment(prev_start, start - 1, pol))
            start = prev_start
        steps.reverse()
        # back from recursion steps to samples: standing samples join the step before them
        step_of = np.array(self._step_of)
        out = []
        for seg in steps:
            rows = np.flatnonzero((step_of >= seg.start) & (step_of <= seg.end))
            out.append(Segment(int(rows[0]), int(rows[-1]), seg.policy))
        return out


def merge_probability(policy: str, probability: float) -> float:
    """P(merge) from CHAMP's current answer: ``policy`` with posterior ``probability``."""
    return probability if policy == "merge" else 1.0 - probability


def segment_track(
    xy: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    dt: float,
    road: RoadMap,
    params: ChampParams | None = None,
    policy_params: PolicyParams | None = None,
) -> tuple[list[Segment], list[str], FloatArray]:
    """Segment one track offline, and report the online answer at every sample.

    Args:
        xy: (K, 2) positions, m.
        heading: (K,) rad.
        speed: (K,) m/s.
        dt: Sample period, s.
        road: The roundabout.
        params: Prior and pruning.
        policy_params: Controller and residual model.

    Returns:
        The MAP segments, the online current policy at each sample (from the data up to
        that sample) and its probability (K,).
    """
    k = len(xy)
    if k < 2:
        raise SegmentationError(f"a track needs at least 2 samples to segment, got {k}")
    champ = OnlineChamp(PolicyLibrary(road, policy_params), dt, params)
    online: list[str] = []
    prob = np.empty(k)
    for i in range(k):
        pol, p = champ.update(xy[i], float(heading[i]), float(speed[i]))
        online.append(pol)
        prob[i] = p
    return champ.segments(), online, prob
