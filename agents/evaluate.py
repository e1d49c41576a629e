"""Evaluate ego agents on paired seeds: success, collisions, time to exit, safety.

Every agent drives the same seeds (the same route and the same traffic at the start),
so differences are paired. Per agent the summary has, each with a 95% confidence interval
over episodes: success, collision and timeout rates (Wilson intervals), mean and p95 time
to exit (over successful episodes), mean minimum time to collision (ground truth,
``info["ttc"]``, capped at 5 s) and harsh-braking events per episode (bootstrap
intervals, 2000 resamples, fixed seed). Paired differences against the first agent use the
same bootstrap over seeds.

Episodes run in ``workers`` processes (one SUMO each), or as Ray actors on a cluster
(:mod:`agents.on_ray`, ``roundabout evaluate --ray``), with the same results.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
from collections.abc import Callable, Sequence
from contextlib import closing
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from agents.scripted import AGENTS, DEFAULT_OBS_MODE, ScriptedAgent

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Reported instead of "no car closing in" for the minimum TTC of an episode, s.
TTC_CAP = 5.0
BOOTSTRAP = 2000


class EvaluationError(ValueError):
    """An agent cannot be evaluated (unknown name, missing or incompatible model)."""


@dataclass(frozen=True)
class EpisodeResult:
    """One episode of one agent."""

    seed: int
    outcome: str  # success, collision or timeout
    time: float  # s from reset to the end
    min_ttc: float  # s, capped at TTC_CAP
    harsh_events: int  # onsets of braking harder than the env's harsh_decel
    route: tuple[int, int]


@dataclass(frozen=True)
class AgentSpec:
    """What to evaluate: a scripted agent's name or a trained model's path."""

    name: str
    obs_mode: str
    env_id: str = "Roundabout-v0"
    options: tuple[tuple[str, Any], ...] = ()


#: The env options that name the roundabout.
ROUNDABOUT_OPTIONS = frozenset({"scenario", "net_file", "route_file", "random_roundabout"})


def agent_spec(
    agent: str,
    obs_mode: str | None = None,
    env_id: str | None = None,
    env_options: Sequence[tuple[str, Any]] = (),
) -> AgentSpec:
    """Check an agent name or model path, and pick its observation mode.

    A scripted agent runs on ``env_id`` (default ``Roundabout-v0``), a trained model on
    ``env_id`` if given, else on the id it was trained on. ``env_options`` (``gym.make``
    keywords) are added to a trained model's own env options, replacing those of the
    same name; if they name a roundabout (:data:`ROUNDABOUT_OPTIONS`: ``net_file=...``,
    say), the model's own roundabout options are dropped, so a model trained on one
    roundabout can be evaluated on another. ``obs_mode`` is not one of them.

    Raises:
        EvaluationError: Unknown agent, missing model, or a model whose config is unreadable.
    """
    from agents.train import check_env_id

    env_id_given = env_id is not None
    env_id = env_id or "Roundabout-v0"
    check_env_id(env_id, EvaluationError)
    given = dict(env_options)
    if "obs_mode" in given:
        raise EvaluationError("give the observation mode with --obs-mode, not as an env option")
    if agent in AGENTS:
        return AgentSpec(
            agent, obs_mode or DEFAULT_OBS_MODE[agent], env_id, tuple(sorted(given.items()))
        )
    path = Path(agent)
    if not (path.suffix == ".zip" or path.is_dir() or "/" in agent or agent.startswith(".")):
        raise EvaluationError(
            f"unknown agent {agent!r}: use one of {sorted(AGENTS)} or a trained model's path"
        )
    from agents.train import load_run_config

    cfg = load_run_config(path)
    mode = cfg["obs_mode"]
    if obs_mode is not None and obs_mode != mode:
        raise EvaluationError(
            f"{agent}: the model was trained on obs_mode {mode!r}, not {obs_mode!r} "
            "(its observation space would not match)"
        )
    trained = dict(cfg.get("env_options", {}))
    # runs from before the decision features were an option (and on by default) had none
    trained.setdefault("decision_features", False)
    if ROUNDABOUT_OPTIONS & set(given):
        # another roundabout named: the model's own choice of one goes, and so does its
        # id's (RoundaboutRandom-v0 fixes scenario="random")
        trained = {k: v for k, v in trained.items() if k not in ROUNDABOUT_OPTIONS}
        given.setdefault("scenario", None)
    options = {**trained, **given}
    model_env = env_id if env_id_given else cfg.get("env_id", env_id)
    return AgentSpec(str(path), mode, model_env, tuple(sorted(options.items())))


class _ModelAgent:
    """A trained SB3 model behind the scripted agents' ``reset()`` / ``act()`` interface."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def reset(self) -> None:
        """Nothing to forget: the policies trained here are feed-forward."""

    def act(self, obs: Any, info: dict[str, Any]) -> Any:
        """The model's deterministic action."""
        action, _ = self.model.predict(obs, deterministic=True)
        return action


def _make_agent(spec: AgentSpec, env: gym.Env[Any, Any]) -> ScriptedAgent | _ModelAgent:
    if spec.name in AGENTS:
        return AGENTS[spec.name].for_env(env)
    from agents.train import load_model

    return _ModelAgent(load_model(Path(spec.name), env))


def make_eval_env(spec: AgentSpec, **extra: Any) -> gym.Env[Any, Any]:
    """The environment an agent is evaluated in (a trained model's wrappers included)."""
    import roundabout_env  # noqa: F401  (registers the ids, also in worker processes)

    options = dict(spec.options)
    options.update(extra)
    options["obs_mode"] = spec.obs_mode
    env = gym.make(spec.env_id, **options)
    if spec.name not in AGENTS:
        from agents.train import wrap_for_training

        env = wrap_for_training(env)
    return env


def outcome_of(info: dict[str, Any]) -> str:
    """How an episode ended, from its last ``info``: collision, success or timeout."""
    if info.get("collision"):
        return "collision"
    return "success" if info.get("is_success") else "timeout"


class EpisodeRunner:
    """One agent and its environment, kept across episodes (a worker process's or actor's)."""

    def __init__(self, spec: AgentSpec) -> None:
        self.env = make_eval_env(spec)
        try:
            self.agent = _make_agent(spec, self.env)
        except BaseException:
            self.close()
            raise
        self.harsh = self.env.unwrapped.config.reward.harsh_decel  # type: ignore[attr-defined]

    def run(self, seed: int) -> EpisodeResult:
        """One episode on ``seed``."""
        env, agent = self.env, self.agent
        obs, info = env.reset(seed=int(seed))
        agent.reset()
        t0, ttc, events, braking = info["time"], TTC_CAP, 0, False
        while True:
            obs, _, term, trunc, info = env.step(agent.act(obs, info))
            ttc = min(ttc, info["ttc"])
            now = info["ego"].acceleration < -self.harsh
            events += int(now and not braking)
            braking = now
            if term or trunc:
                break
        return EpisodeResult(
            int(seed), outcome_of(info), info["time"] - t0, ttc, events, info["route"]
        )

    def close(self) -> None:
        """End the environment."""
        with closing(self.env):
            pass


def run_episodes(spec: AgentSpec, seeds: Sequence[int]) -> list[EpisodeResult]:
    """Run one agent on ``seeds`` in this process."""
    with closing(EpisodeRunner(spec)) as runner:
        return [runner.run(seed) for seed in seeds]


def _run_chunk(args: tuple[AgentSpec, list[int]]) -> list[EpisodeResult]:
    return run_episodes(*args)


def evaluate(spec: AgentSpec, seeds: Sequence[int], workers: int = 1) -> list[EpisodeResult]:
    """Run ``spec`` on every seed, in ``workers`` processes; results in seed order."""
    seeds = [int(s) for s in seeds]
    if workers <= 1 or len(seeds) < 2:
        return run_episodes(spec, seeds)
    chunks = [seeds[i::workers] for i in range(workers) if seeds[i::workers]]
    with mp.get_context("spawn").Pool(len(chunks)) as pool:
        parts = pool.map(_run_chunk, [(spec, c) for c in chunks])
    by_seed = {r.seed: r for part in parts for r in part}
    return [by_seed[s] for s in seeds]


# ---------------------------------------------------------------------- statistics
def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a rate."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def bootstrap(
    values: Sequence[float] | np.ndarray, stat: Callable[[np.ndarray], float], seed: int = 0
) -> tuple[float, float]:
    """95% percentile bootstrap interval of ``stat`` over ``values``."""
    arr = np.asarray(values, dtype=np.float64)
    if len(arr) == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(arr), (BOOTSTRAP, len(arr)))
    stats = np.array([stat(arr[i]) for i in idx])
    lo, hi = np.percentile(stats, [2.5, 97.5])
    return (float(lo), float(hi))


def _p95(a: np.ndarray) -> float:
    return float(np.percentile(a, 95))


def summarise(results: Sequence[EpisodeResult]) -> dict[str, Any]:
    """The per-agent summary (rates, times, safety), each with its 95% interval."""
    n = len(results)
    out: dict[str, Any] = {"episodes": n}
    for outcome in ("success", "collision", "timeout"):
        k = sum(r.outcome == outcome for r in results)
        out[f"{outcome}_rate"] = k / n if n else math.nan
        out[f"{outcome}_rate_ci95"] = list(wilson(k, n))
    times = [r.time for r in results if r.outcome == "success"]
    out["mean_time_to_exit"] = float(np.mean(times)) if times else math.nan
    out["mean_time_to_exit_ci95"] = list(bootstrap(times, np.mean))
    out["p95_time_to_exit"] = _p95(np.array(times)) if times else math.nan
    out["p95_time_to_exit_ci95"] = list(bootstrap(times, _p95))
    ttc = [r.min_ttc for r in results]
    out["mean_min_ttc"] = float(np.mean(ttc)) if ttc else math.nan
    out["mean_min_ttc_ci95"] = list(bootstrap(ttc, np.mean))
    harsh = [float(r.harsh_events) for r in results]
    out["harsh_braking_per_episode"] = float(np.mean(harsh)) if harsh else math.nan
    out["harsh_braking_per_episode_ci95"] = list(bootstrap(harsh, np.mean))
    return out


def paired_difference(a: Sequence[EpisodeResult], b: Sequence[EpisodeResult]) -> dict[str, Any]:
    """``b`` minus ``a`` on the same seeds, with 95% bootstrap intervals.

    Success and collision rates, harsh-braking events per episode and time to exit (on
    the seeds both agents finished).
    """
    if [r.seed for r in a] != [r.seed for r in b]:
        raise ValueError("paired comparison needs the same seeds in the same order")
    col = np.array(
        [
            float(y.outcome == "collision") - float(x.outcome == "collision")
            for x, y in zip(a, b, strict=True)
        ]
    )
    both = [
        (x.time, y.time) for x, y in zip(a, b, strict=True) if x.outcome == y.outcome == "success"
    ]
    dt = np.array([y - x for x, y in both])
    suc = np.array(
        [
            float(y.outcome == "success") - float(x.outcome == "success")
            for x, y in zip(a, b, strict=True)
        ]
    )
    harsh = np.array([float(y.harsh_events - x.harsh_events) for x, y in zip(a, b, strict=True)])
    return {
        "seeds": len(col),
        "success_rate_difference": float(suc.mean()) if len(suc) else math.nan,
        "success_rate_difference_ci95": list(bootstrap(suc, np.mean)),
        "harsh_braking_difference": float(harsh.mean()) if len(harsh) else math.nan,
        "harsh_braking_difference_ci95": list(bootstrap(harsh, np.mean)),
        "collision_rate_difference": float(col.mean()) if len(col) else math.nan,
        "collision_rate_difference_ci95": list(bootstrap(col, np.mean)),
        "both_succeeded": len(dt),
        "time_to_exit_difference": float(dt.mean()) if len(dt) else math.nan,
        "time_to_exit_difference_ci95": list(bootstrap(dt, np.mean)),
    }


def report(results: dict[str, list[EpisodeResult]], specs: dict[str, AgentSpec]) -> dict[str, Any]:
    """The JSON document: per-agent summaries, paired differences to the first agent."""
    names = list(results)
    doc: dict[str, Any] = {
        "agents": {
            name: {"obs_mode": specs[name].obs_mode, **summarise(res)}
            for name, res in results.items()
        },
        "seeds": [r.seed for r in results[names[0]]] if names else [],
    }
    if len(names) > 1:
        base = names[0]
        doc["paired"] = {
            f"{name} - {base}": paired_difference(results[base], results[name])
            for name in names[1:]
        }
    doc["episodes"] = {name: [asdict(r) for r in res] for name, res in results.items()}
    return doc


def table(doc: dict[str, Any]) -> str:
    """A Markdown table of the summaries."""

    def ci(d: dict[str, Any], key: str, fmt: str, scale: float = 1.0) -> str:
        lo, hi = d[f"{key}_ci95"]
        v = d[key]
        if isinstance(v, float) and math.isnan(v):
            return "-"
        return f"{format(v * scale, fmt)} [{format(lo * scale, fmt)}, {format(hi * scale, fmt)}]"

    head = (
        "| agent | obs | episodes | success % | collision % | timeout % | time to exit s "
        "| p95 s | min TTC s | harsh brakes/ep |"
    )
    rows = [head, "|" + "---|" * 10]
    for name, d in doc["agents"].items():
        rows.append(
            f"| {name} | {d['obs_mode']} | {d['episodes']} | {ci(d, 'success_rate', '.1f', 100)} "
            f"| {ci(d, 'collision_rate', '.1f', 100)} | {ci(d, 'timeout_rate', '.1f', 100)} "
            f"| {ci(d, 'mean_time_to_exit', '.1f')} | {ci(d, 'p95_time_to_exit', '.1f')} "
            f"| {ci(d, 'mean_min_ttc', '.2f')} | {ci(d, 'harsh_braking_per_episode', '.2f')} |"
        )
    return "\n".join(rows)


def write_json(doc: dict[str, Any], path: Path) -> None:
    """Write ``doc`` atomically (NaN as null; other non-JSON values as their ``str``)."""
    from predictor.tracks import atomic_output

    def clean(x: Any) -> Any:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x

    with atomic_output(path) as handle:
        handle.write(json.dumps(clean(doc), indent=1, default=str) + "\n")


#: Bar colours of the observation modes in :func:`plot_figure`.
MODE_COLOURS = {"truth": "#4c72b0", "measured": "#dd8452", "predicted": "#55a868"}


def plot_figure(doc: dict[str, Any]) -> Figure:
    """The comparison as a figure: success, collisions, time to exit, min TTC, 95% CIs.

    One panel per quantity, horizontal bars, the agents down the shared y axis (a model
    by its run's folder name), coloured by observation mode.
    """
    from matplotlib.artist import Artist
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from roundabout_env.plotting import new_figure

    names = list(doc["agents"])
    panels = [
        ("success_rate", "success [%]", 100),
        ("collision_rate", "collision [%]", 100),
        ("mean_time_to_exit", "time to exit [s]\n(successful episodes)", 1),
        ("mean_min_ttc", f"min time to collision [s]\n(capped at {TTC_CAP:g} s)", 1),
    ]
    modes = [doc["agents"][n].get("obs_mode", "") for n in names]
    colours = [MODE_COLOURS.get(m, "#8c8c8c") for m in modes]
    labels = [Path(n).name if "/" in n else n for n in names]  # a model: its run's name
    fig = new_figure(12.0, 1.9 + 0.32 * len(names))
    y = np.arange(len(names))
    axes = fig.subplots(1, len(panels), sharey=True)
    for ax, (key, title, scale) in zip(np.atleast_1d(axes), panels, strict=True):
        vals = np.array([_num(doc["agents"][n][key]) * scale for n in names])
        cis = np.array([[_num(v) for v in doc["agents"][n][f"{key}_ci95"]] for n in names])
        cis = cis.reshape(len(names), 2) * scale
        err = np.nan_to_num(np.abs(np.vstack([vals - cis[:, 0], cis[:, 1] - vals])))
        ax.barh(y, np.nan_to_num(vals), xerr=err, capsize=3, color=colours, height=0.7,
                error_kw={"lw": 1.0})  # fmt: skip
        for yi in y[np.isnan(vals)]:  # no value (no successful episode): say so
            ax.text(0, yi, " n/a", va="center", fontsize=8, color="0.3")
        ax.set_title(title, fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(axis="x", lw=0.4, color="0.85")
        ax.set_axisbelow(True)
    first = np.atleast_1d(axes)[0]
    first.set_yticks(y, labels)
    first.invert_yaxis()  # the first agent on top, as in the table
    handles: list[Artist] = [Patch(color=MODE_COLOURS[m], label=f"obs mode: {m}")
                             for m in MODE_COLOURS if m in modes]  # fmt: skip
    handles.append(Line2D([], [], color="k", lw=1.0, marker="|", ms=8, label="95% interval"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
               frameon=False)  # fmt: skip
    episodes = sorted({int(d["episodes"]) for d in doc["agents"].values()})
    n_ep = "/".join(str(e) for e in episodes)
    fig.suptitle(f"Agents on the same seeds ({n_ep} episodes each): mean with 95% interval",
                 fontsize=10)  # fmt: skip
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig


def _num(x: Any) -> float:
    """A JSON number, NaN for null (what :func:`write_json` writes for NaN)."""
    return math.nan if x is None else float(x)


def plot(doc: dict[str, Any], path: Path) -> None:
    """Write :func:`plot_figure` of ``doc`` to ``path`` (PNG, SVG, PDF)."""
    from roundabout_env.plotting import save_figure

    save_figure(plot_figure(doc), path)
