"""The ``roundabout`` command line: a thin layer over the library (nothing imports it).

The command-line contract is in ``docs/cli.md``. A user error (bad input, a missing or
unreadable file, an output in a missing directory, a bad option) is one line on stderr,
``roundabout <command>: error: <what and where>``, with exit status 2, and no partly
written output file: outputs are checked to be writable before any work and written
atomically. User errors are the project's own exception types (:data:`USER_ERRORS`);
anything else is a bug and ends in Python's full traceback, exit status 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from contextlib import closing
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

if TYPE_CHECKING:
    from predictor.importers import ImportResult
    from predictor.roadmap import Arm, RoadMap
    from predictor.tracks import Tracks


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


#: The project's error types that mean bad user input (files, options, maps, runs), by
#: module: each is printed as one line with exit status 2. Every other exception is a bug
#: and propagates with its traceback. A module that was never imported cannot have
#: raised its errors, so :func:`user_error_types` imports nothing.
USER_ERRORS: dict[str, tuple[str, ...]] = {
    "predictor.tracks": ("TrackFileError", "OutputPathError"),
    "predictor.importers": ("TrackImportError",),
    "predictor.roadmap": ("RoadMapError",),
    "predictor.policies": ("PolicyError",),
    "predictor.champ": ("SegmentationError",),
    "predictor.stack": ("StackError",),
    "predictor.ukf": ("FilterDivergedError",),
    "roundabout_env.config": ("ConfigError",),
    "roundabout_env.scenarios": ("UnknownScenarioError",),
    "roundabout_env.scenarios.osm": ("OsmImportError",),
    "roundabout_env.sumo_home": ("SumoNotFoundError",),
    "roundabout_env.sumo_adapter": ("SumoConfigError", "SumoStartError"),
    "roundabout_env.recorder": ("RecordingError",),
    "agents.train": ("TrainingError",),
    "agents.evaluate": ("EvaluationError",),
    "agents.episode": ("EpisodeError",),
}


def user_error_types() -> tuple[type[BaseException], ...]:
    """:class:`CliError` and the :data:`USER_ERRORS` of the modules imported so far."""
    found: list[type[BaseException]] = [CliError]
    for module, names in USER_ERRORS.items():
        mod = sys.modules.get(module)
        if mod is not None:
            found += [getattr(mod, name) for name in names]
    return tuple(found)


class _Parser(argparse.ArgumentParser):
    """argparse, but errors are one line (no usage dump) and exit status 2."""

    #: The sub-command parsers by name (set by :func:`build_parser`).
    commands: Mapping[str, argparse.ArgumentParser]

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text}")
    return value


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= value <= 1.0:  # NaN fails too
        raise argparse.ArgumentTypeError(f"must be a probability in [0, 1], got {text}")
    return value


def _int_at_least(low: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


#: Seeds: integers >= 0.
_seed = _int_at_least(0)


class _Progress:
    """A progress bar on stderr over the stack's frames (tqdm, only on a terminal).

    Called as ``progress(done, total)`` by the library; :meth:`summary` gives the
    throughput line printed at the end of the command.
    """

    def __init__(self, label: str) -> None:
        import time

        self._label = label
        self._start = time.perf_counter()
        self._bar = None
        self.frames = 0
        if sys.stderr.isatty():
            try:
                from tqdm import tqdm
            except ImportError:  # the bar is optional
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(desc=label, unit=" frames", file=sys.stderr, leave=False)

    def __call__(self, done: int, total: int) -> None:
        if self._bar is not None:
            if self._bar.total != total:
                self._bar.total = total
            self._bar.update(done - self.frames)
        self.frames = done

    def summary(self, rows: int) -> str:
        """``N frames (M rows) in T s: F frames/s, R rows/s`` (closes the bar)."""
        import time

        if self._bar is not None:
            self._bar.close()
        took = max(time.perf_counter() - self._start, 1e-9)
        return (
            f"{self._label}: {self.frames} frames ({rows} rows) in {took:.2f} s: "
            f"{self.frames / took:,.0f} frames/s, {rows / took:,.0f} rows/s"
        )


# ---------------------------------------------------------------------------- commands
def _scenario_from_args(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from roundabout_env.scenarios import Scenario, get_scenario

    if args.net is not None:
        if args.scenario is not None:
            raise CliError("give either --scenario or --net, not both")
        from roundabout_env.envs.world import check_root, check_route_file

        _check_input_file(args.net, "SUMO net file")
        check_root(args.net, "net", "--net", "a SUMO network")
        if args.routes is not None:
            _check_input_file(args.routes, "SUMO route file")
            check_route_file(args.routes, "--routes")
        return Scenario.from_net(args.net, args.routes)
    if args.routes is not None:
        raise CliError("--routes goes with --net")
    return get_scenario(args.scenario or "paper")


def cmd_record(args: argparse.Namespace) -> int:
    """``roundabout record``: SUMO ground truth to a trajectory CSV."""
    from predictor.roadmap import load_sumo_net
    from predictor.tracks import check_writable, write_tracks
    from roundabout_env.recorder import complete_passages, record

    check_writable(args.out)
    if args.plot:
        _check_picture(args.plot)
    scenario = _scenario_from_args(args)
    road = load_sumo_net(scenario.net_file)
    tracks = record(
        scenario,
        args.seconds,
        args.seed,
        density=args.density,
        step_length=args.step,
        backend=args.backend,
        road=road,
        indicator=args.indicator,
    )
    if len(tracks) == 0:
        raise CliError(f"no vehicle entered the net in {args.seconds:g} s; record for longer")
    write_tracks(tracks, args.out)
    passages = complete_passages(tracks, road, end_time=args.seconds)
    routes = getattr(args, "routes", None)
    traffic = f"with the traffic of {routes}" if routes else f"at {args.density} density"
    print(
        f"recorded {len(tracks.track_ids())} vehicles ({len(passages)} complete passages), "
        f"{len(tracks)} rows, {args.seconds:g} s of '{scenario.name}' "
        f"{traffic}, seed {args.seed} -> {args.out}"
    )
    if args.plot:
        _plot(tracks, road, args.plot, f"{scenario.name}, {args.density} traffic, seed {args.seed}")
        print(f"picture -> {args.plot}")
    return 0


def _check_input_file(path: str, what: str) -> None:
    """A CliError naming ``path`` unless it is a readable file."""
    import os

    p = Path(path)
    if not p.exists():
        raise CliError(f"{path}: {what} not found")
    if not p.is_file():
        raise CliError(f"{path}: {what} is not a file")
    if not os.access(p, os.R_OK):
        raise CliError(f"{path}: {what} is not readable (permission denied)")


def _check_picture(path: str) -> None:
    """Refuse, before any work, a picture path of an unknown format or that is unwritable."""
    from matplotlib.backend_bases import FigureCanvasBase

    from predictor.tracks import check_writable

    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    known = FigureCanvasBase.get_supported_filetypes()
    if fmt not in known:
        raise CliError(
            f"cannot write a picture as {Path(path).name!r}: unknown format {fmt!r}; "
            f"use one of {', '.join(sorted(known))}"
        )
    check_writable(path)


def _read_input(path: str, min_rows: int, what: str) -> Tracks:
    """Read a trajectory CSV whose every track has at least ``min_rows`` rows.

    The library's own checks of these (a plain ValueError deep in the stack) would not
    name the file; here they do, before any work.
    """
    from predictor.tracks import read_tracks

    tracks = read_tracks(path)
    if len(tracks) == 0:
        raise CliError(f"{path}: the file has no rows")
    lengths = [(tid, len(idx)) for tid, idx in tracks.groups()]
    for tid, n in lengths:
        if n < min_rows:
            raise CliError(
                f"{path}: track {tid!r} has {n} row(s), too short to {what} (needs {min_rows})"
            )
    if max(n for _, n in lengths) < 2:
        raise CliError(f"{path}: no track has two rows, so there is no time step")
    return tracks


def _stack_error(path: str, exc: Exception) -> CliError:
    """The prediction stack's error on the rows of ``path``, naming the file."""
    return CliError(f"{path}: {exc}")


def _plot(tracks, road, path: str, title: str) -> None:  # type: ignore[no-untyped-def]
    from roundabout_env.plotting import save_figure, tracks_figure

    save_figure(tracks_figure(tracks, road, title=title), path)


def cmd_noisify(args: argparse.Namespace) -> int:
    """``roundabout noisify``: add the paper's measurement noise (eq. 14).

    With any of ``--indicator-compliance``, ``--indicator-miss``, ``--indicator-false``
    the ``indicator`` column is sensed (the others at
    :class:`~predictor.indicators.IndicatorModel`'s defaults); without them it is copied.
    """
    import dataclasses

    import numpy as np

    from predictor.indicators import IndicatorModel
    from predictor.tracks import check_writable, noisify, read_tracks, write_tracks

    check_writable(args.out)
    rates = {"compliance": args.indicator_compliance, "miss_rate": args.indicator_miss,
             "false_rate": args.indicator_false}  # fmt: skip
    given = {k: v for k, v in rates.items() if v is not None}
    model = dataclasses.replace(IndicatorModel(), **given) if given else None
    tracks = read_tracks(args.input)
    if len(tracks) == 0:
        raise CliError(f"{args.input}: the file has no rows")
    if model is not None and tracks.indicator is None:
        raise CliError(
            f"{args.input}: no indicator column to sense (--indicator-* options); "
            "roundabout record --indicator writes it"
        )
    noisy = noisify(tracks, args.xy_std, args.heading_std, rng=np.random.default_rng(args.seed),
                    indicator_model=model)  # fmt: skip
    write_tracks(noisy, args.out)
    sensed = ""
    if model is not None:
        sensed = (
            f", indicators sensed (compliance {model.compliance:g}, miss {model.miss_rate:g}, "
            f"false {model.false_rate:g})"
        )
    print(
        f"added noise (xy std {args.xy_std:g} m, heading std {args.heading_std:g} rad, "
        f"seed {args.seed}{sensed}) to {len(noisy)} rows -> {args.out}"
    )
    return 0


def cmd_estimate(args: argparse.Namespace) -> int:
    """``roundabout estimate``: UKF estimates and their standard deviations per row."""
    from predictor.estimation import estimate_tracks
    from predictor.roadmap import load_map
    from predictor.stack import StackError
    from predictor.tracker import PAPER_UKF, FilterParams
    from predictor.tracks import check_writable, write_tracks
    from predictor.ukf import FilterDivergedError

    check_writable(args.out)
    base = PAPER_UKF if args.filter == "ukf" else FilterParams()
    params = dataclasses.replace(base, xy_std=args.xy_std, heading_std=args.heading_std)
    tracks = _read_input(args.input, params.init_samples, "initialise a filter")
    road = load_map(args.map) if args.map else None
    progress = _Progress("estimate")
    try:
        est = estimate_tracks(tracks, params, road, smooth=args.smooth, progress=progress)
    except (StackError, FilterDivergedError) as exc:
        raise _stack_error(args.input, exc) from None
    write_tracks(est, args.out)
    mode = "smoothed" if args.smooth else "causal"
    aid = f", map {args.map}" if args.map else ""
    print(
        f"estimated {len(est.track_ids())} tracks, {len(est)} rows ({args.filter}, {mode}{aid}) "
        f"-> {args.out}"
    )
    print(progress.summary(len(tracks)))
    return 0


def cmd_segment(args: argparse.Namespace) -> int:
    """``roundabout segment``: CHAMP policy and change points of every row."""
    import numpy as np

    from predictor.champ import SegmentationError
    from predictor.roadmap import load_map
    from predictor.segmentation import Source, segment_tracks
    from predictor.stack import StackError
    from predictor.tracker import FilterParams
    from predictor.tracks import check_writable, write_tracks
    from predictor.ukf import FilterDivergedError

    check_writable(args.out)
    source: Source = "none" if args.no_filter else ("causal" if args.causal else "smooth")
    min_rows = 2 if args.no_filter else FilterParams().init_samples
    tracks = _read_input(args.input, min_rows, "segment")
    road = load_map(args.map)
    progress = _Progress("segment")
    try:
        seg = segment_tracks(tracks, road, source=source, online=args.online,
                             map_aid=not args.no_map_aid, progress=progress)  # fmt: skip
    except (SegmentationError, StackError, FilterDivergedError) as exc:
        raise _stack_error(args.input, exc) from None
    write_tracks(seg, args.out)
    changes = int(seg.extra["changepoint"].sum())
    merges = int(np.sum((seg.policy == "merge") & (seg.extra["changepoint"] == 1)))
    print(
        f"segmented {len(seg.track_ids())} tracks ({source}): {changes} segments, {merges} "
        f"merges -> {args.out}"
    )
    print(progress.summary(len(tracks)))
    return 0


def cmd_forecast(args: argparse.Namespace) -> int:
    """``roundabout forecast``: route hypotheses with probabilities, every ``--every`` s."""
    from predictor.champ import SegmentationError
    from predictor.forecast import ForecastParams, forecast_table
    from predictor.roadmap import load_map
    from predictor.stack import StackError
    from predictor.tracks import atomic_output, check_writable
    from predictor.ukf import FilterDivergedError

    check_writable(args.out)
    if args.horizon > 5.0:
        raise CliError(f"--horizon must be at most 5 s, got {args.horizon:g}")
    tracks = _read_input(args.input, 1, "forecast")
    road = load_map(args.map)
    progress = _Progress("forecast")
    try:
        rows = forecast_table(
            tracks, road, params=ForecastParams(horizon=args.horizon), every=args.every,
            model=args.model, filtered=not args.no_filter, map_aid=not args.no_map_aid,
            progress=progress,
        )  # fmt: skip
    except (SegmentationError, StackError, FilterDivergedError) as exc:
        raise _stack_error(args.input, exc) from None
    cols = "track_id,t0,hypothesis,probability,time,x,y"
    with atomic_output(args.out) as handle:
        handle.write(cols + (",std_x,std_y,cov_xy" if args.spread else "") + "\n")
        lines = rows.csv_lines(spread=args.spread)
        if lines:
            handle.write("\n".join(lines) + "\n")
    origins = rows.origins()
    print(f"forecast {origins} (track, t0) pairs, {len(rows)} rows ({args.model}) -> {args.out}")
    print(progress.summary(len(tracks)))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """``roundabout demo``: SUMO traffic through the whole prediction stack."""
    from roundabout_env.demo import run_demo
    from roundabout_env.scenarios import get_scenario

    _check_picture(args.out)
    if args.episode != "none":
        from agents.episode import check_episode_path

        check_episode_path(args.episode)  # e.g. an .mp4 without ffmpeg: before any work
    scenario = get_scenario(args.scenario)
    summary = run_demo(scenario, args.seconds, args.seed, args.out)
    for line in summary.lines():
        print(line)
    print(f"picture of t = {summary.picture_time:.1f} s -> {args.out}")
    if args.episode != "none":
        from agents.episode import describe, record_episode

        env_id = _ENV_OF_SCENARIO.get(args.scenario)
        if env_id is None:
            print(f"no environment for scenario {args.scenario!r}: episode not recorded")
            return 0
        print(describe(record_episode(args.episode, env_id=env_id, seed=args.seed)))
    return 0


#: The registered environment of each shipped scenario, for the demo's episode.
_ENV_OF_SCENARIO = {
    "paper": "Roundabout-v0",
    "two-lane": "RoundaboutTwoLane-v0",
    "three-arm": "RoundaboutThreeArm-v0",
}


def _seed_list(text: str) -> list[int]:
    """``0-199``, ``1,2,5`` or a mix (``0-9,20``): non-negative integer seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            a, b = int(lo), int(hi) if hi else int(lo)
            if a < 0 or b < a:
                raise ValueError
            seeds.extend(range(a, b + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"seeds must look like 0-199 or 1,2,5, got {text!r}"
        ) from None
    return seeds


def _env_options(
    pairs: Sequence[str], flag: str = "--env-option"
) -> tuple[tuple[str, object], ...]:
    """``--env-option key=value`` pairs (or ``flag``'s), values read as JSON where they parse."""
    import json

    out = []
    for pair in pairs:
        key, eq, raw = pair.partition("=")
        if not eq or not key:
            raise CliError(f"{flag} wants key=value, got {pair!r}")
        try:
            value: object = json.loads(raw)
        except ValueError:
            value = raw
        out.append((key.strip(), value))
    return tuple(out)


def cmd_train(args: argparse.Namespace) -> int:
    """``roundabout train``: a stable-baselines3 agent on a roundabout env."""
    from agents.imitation import ImitationConfig
    from agents.train import TrainConfig, train

    imitation = None
    if args.imitate is not None:
        given = {"rounds": args.imitation_rounds, "episodes": args.imitation_episodes}
        imitation = ImitationConfig(
            teacher=args.imitate, **{k: v for k, v in given.items() if v is not None}
        )
    elif args.imitation_rounds is not None or args.imitation_episodes is not None:
        raise CliError("--imitation-rounds and --imitation-episodes need --imitate TEACHER")
    cfg = TrainConfig(
        algo=args.algo,
        obs_mode=args.obs_mode,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        seed=args.seed,
        out=args.out,
        env_id=args.env,
        env_options=_env_options(args.env_option),
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        checkpoint_every=args.checkpoint_every,
        progress=not args.no_progress,
        engine=args.engine,
        ray_address=args.ray_address,
        imitation=imitation,
        hyperparameters=_env_options(args.hyperparameter, "--hyperparameter"),
        init_from=args.init_from,
    )
    doc = train(cfg, resume=args.resume)  # TrainingError, ConfigError: one line
    dagger = doc.get("imitation")
    then = (
        f"DAgger from {dagger['teacher']} ({dagger['steps']} labelled steps), then "
        if dagger
        else ""
    )
    print(
        f"trained {doc['algo']} on {doc['env_id']} ({doc['obs_mode']}): {then}"
        f"{doc['trained_timesteps']} steps of RL ({doc['wall_seconds']:.0f} s in all) -> "
        f"{args.out}/{'rllib' if doc.get('engine') == 'rllib' else 'model.zip'}"
    )
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """``roundabout evaluate``: agents on the same seeds; a table, JSON and a bar chart."""
    from agents.evaluate import (
        agent_spec,
        evaluate,
        make_eval_env,
        plot,
        report,
        table,
        write_json,
    )
    from predictor.tracks import check_writable

    if args.json is not None:
        check_writable(args.json)
    if args.plot is not None:
        _check_picture(args.plot)
    seeds = args.seeds if args.seeds is not None else list(range(args.episodes or 100))
    if args.seeds is not None and args.episodes is not None and args.episodes != len(seeds):
        raise CliError(f"--episodes {args.episodes} but --seeds gives {len(seeds)} seeds")
    options = _env_options(args.env_option)
    specs = {a: agent_spec(a, args.obs_mode, args.env, options) for a in args.agent}
    for spec in specs.values():
        # a bad option or net fails here, in one line, before any worker starts
        with closing(make_eval_env(spec)):
            pass
    if args.ray is not None:
        from agents.evaluate import EvaluationError
        from agents.on_ray import connected, evaluate_on_ray

        with connected(args.ray or None, args.workers, EvaluationError):
            results = {
                name: evaluate_on_ray(spec, seeds, args.workers) for name, spec in specs.items()
            }
    else:
        workers = args.workers or 2
        results = {name: evaluate(spec, seeds, workers=workers) for name, spec in specs.items()}
    doc = report(results, specs)
    ids = {spec.env_id for spec in specs.values()}
    doc["env_id"] = ids.pop() if len(ids) == 1 else {a: spec.env_id for a, spec in specs.items()}
    doc["env_options"] = {a: dict(spec.options) for a, spec in specs.items()}
    print(table(doc))
    for pair, d in doc.get("paired", {}).items():
        lo, hi = d["time_to_exit_difference_ci95"]
        clo, chi = d["collision_rate_difference_ci95"]
        print(
            f"{pair}: time to exit {d['time_to_exit_difference']:+.2f} s [{lo:+.2f}, {hi:+.2f}] "
            f"on {d['both_succeeded']} seeds both finished; collision rate "
            f"{100 * d['collision_rate_difference']:+.1f} pp [{100 * clo:+.1f}, {100 * chi:+.1f}]"
        )
    if args.json is not None:
        write_json(doc, Path(args.json))
        print(f"-> {args.json}")
    if args.plot is not None:
        plot(doc, Path(args.plot))
        print(f"-> {args.plot}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``roundabout plot``: the net and the tracks, coloured by policy."""
    from predictor.roadmap import load_map
    from predictor.tracks import read_tracks

    _check_picture(args.out)
    tracks = read_tracks(args.input)
    if args.map is not None:
        road = load_map(args.map)
    else:
        from roundabout_env.scenarios import get_scenario

        road = load_map(get_scenario(args.scenario).net_file)
    _plot(tracks, road, args.out, Path(args.input).name)
    print(f"picture of {len(tracks.track_ids())} tracks -> {args.out}")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    """``roundabout scenarios``: list the shipped scenarios."""
    from roundabout_env.scenarios import DENSITIES, get_scenario, scenario_names

    for name in scenario_names():
        sc = get_scenario(name)
        print(f"{name:12s} {sc.description}")
    print("densities (vehicles/hour/arm): " + ", ".join(f"{k}={v:g}" for k, v in DENSITIES.items()))
    return 0


def cmd_map(args: argparse.Namespace) -> int:
    """``roundabout map``: summarise a map, optionally export its JSON geometry."""
    import json

    from predictor.roadmap import load_map
    from predictor.tracks import atomic_output, check_writable

    if args.json:
        check_writable(args.json)
    road = load_map(args.map)
    geo = road.to_json_dict()
    print(
        f"{args.map}: centre ({geo['centre'][0]:.2f}, {geo['centre'][1]:.2f}) m, ring radius "
        f"{road.ring_radius:.2f} m, {geo['ring_lanes']} ring lane(s), {len(road.arms)} arms "
        "(numbered counter-clockwise from west, docs/conventions.md):"
    )
    for arm in road.arms:
        print(f"  arm {arm.index} at {_arm_angle(arm)} deg: {_arm_kind(arm)}")
    if args.json:
        with atomic_output(args.json) as handle:
            handle.write(json.dumps(geo, indent=2) + "\n")
        print(f"geometry -> {args.json}")
    return 0


def _arm_kind(arm: Arm) -> str:
    """``entry and exit``, ``entry only`` or ``exit only``."""
    return {(True, True): "entry and exit", (True, False): "entry only"}.get(
        (bool(arm.approach_edges), bool(arm.exit_edges)), "exit only"
    )


def _arm_angle(arm: Arm) -> str:
    """The arm's angle in degrees, one decimal (``0.0``, never ``-0.0``)."""
    return f"{math.degrees(arm.angle):.1f}".replace("-0.0", "0.0")


def cmd_net_from_osm(args: argparse.Namespace) -> int:
    """``roundabout net from-osm``: a SUMO net with a roundabout from an OSM extract."""
    from predictor.roadmap import load_sumo_net
    from roundabout_env.scenarios.osm import net_from_osm, net_roundabouts

    net_from_osm(args.input, args.out, roundabout=args.roundabout)
    road = load_sumo_net(args.out)
    found = net_roundabouts(args.out)
    routes = road.od_routes()
    ring = set(road.ring_edges)
    to_ring = [  # from a route's start to its first ring edge, along lane 0
        sum(road.lanes[f"{e}_0"].length for e in edges[: [e in ring for e in edges].index(True)])
        for edges in routes.values()
    ]
    arms = ", ".join(
        _arm_angle(arm) + ("" if _arm_kind(arm) == "entry and exit" else f" ({_arm_kind(arm)})")
        for arm in road.arms
    )
    others = [rb.describe() for rb in found[1:]]
    which = found[0].describe() + (
        f", 1 of {len(found)} (the others: {'; '.join(others)}; --roundabout WAY picks one)"
        if others
        else ""
    )
    print(
        f"{args.input} -> {args.out}: roundabout of {which}: ring radius {road.ring_radius:.2f} "
        f"m, {len(road.ring_lane_radii)} ring lane(s), {len(road.arms)} arms at {arms} deg "
        f"(numbered counter-clockwise from west), {len(routes)} routes between them, starting "
        f"{min(to_ring):.0f} to {max(to_ring):.0f} m before the ring"
    )
    return 0


def _write_import(result: ImportResult, out: str, what: str) -> None:
    """Write an importer's table to ``out`` and print its one-line summary."""
    from predictor.tracks import write_tracks

    write_tracks(result.tracks, out, float_format=result.float_format)
    print(f"imported {what}: {result.summary()} -> {out}")


def cmd_import_interaction(args: argparse.Namespace) -> int:
    """``roundabout import interaction``: INTERACTION vehicle track files to one CSV."""
    from predictor.importers import import_interaction
    from predictor.tracks import check_writable

    check_writable(args.out)
    result = import_interaction(args.input)
    n = len(args.input)
    _write_import(result, args.out, f"{n} INTERACTION file{'s' if n > 1 else ''}")
    return 0


def cmd_import_round(args: argparse.Namespace) -> int:
    """``roundabout import round``: rounD recordings of a data folder to one CSV."""
    from predictor.importers import import_round
    from predictor.tracks import check_writable

    check_writable(args.out)
    if (args.map is None) != (args.map_out is None):
        raise CliError("--map and --map-out go together (the location's map, and where to "
                       "write it in the tracks' frame)")  # fmt: skip
    if args.map_out is not None:
        check_writable(args.map_out)
        _check_input_file(args.map, "map")
    result = import_round(args.input, args.recording)
    if args.map is not None:
        from predictor.importers import round_utm_origin

        origin = round_utm_origin(args.input, args.recording)
        road = _round_map(args.map, args.map_out, origin, result.tracks)
    _write_import(result, args.out, f"rounD {args.input}")
    if args.map is not None:
        print(f"map {args.map} in the tracks' frame (UTM origin {origin[0]:.3f}, "
              f"{origin[1]:.3f}): {len(road.arms)} arms -> {args.map_out}")  # fmt: skip
    return 0


def _round_map(src: str, dst: str, origin: tuple[float, float], tracks: Tracks) -> RoadMap:
    """Write lanelet2 map ``src`` at ``dst`` in the tracks' frame, checked first.

    Written to a temporary file beside ``dst``, loaded, checked to lie under the tracks
    (at least half of the track points within 20 m of a lane: else the origin or the map
    is not the recording's), then moved into place, so a bad map leaves an old ``dst``.
    """
    import os
    import tempfile

    import numpy as np

    from predictor.lanelet import load_lanelet_map, write_osm_xy
    from predictor.roadmap import RoadMapError

    folder = os.path.dirname(os.path.abspath(dst))
    handle, tmp = tempfile.mkstemp(suffix=".osm_xy", dir=folder)
    os.close(handle)
    try:
        write_osm_xy(src, tmp, utm_origin=origin)
        try:
            road = load_lanelet_map(tmp)
        except RoadMapError as exc:
            reason = str(exc).split(": ", 1)[-1]
            raise CliError(f"{src}: {reason}") from None
        xy = np.column_stack([tracks.x, tracks.y])[:: max(1, len(tracks) // 2000)]
        _, lateral, _ = road.nearest_lane(xy)
        near = float(np.mean(np.abs(lateral) < 20.0)) if len(xy) else 1.0
        if near < 0.5:
            raise CliError(
                f"{src}: only {near:.0%} of the track points are within 20 m of its lanes in "
                f"the tracks' frame (UTM origin {origin[0]:.3f}, {origin[1]:.3f}): is it the "
                "map of this recording's location?"
            )
        os.replace(tmp, dst)
        return road
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def cmd_import_sumo_fcd(args: argparse.Namespace) -> int:
    """``roundabout import sumo-fcd``: SUMO's FCD output to a CSV of vehicle centres."""
    from predictor.importers import import_sumo_fcd
    from predictor.tracks import check_writable

    check_writable(args.out)
    result = import_sumo_fcd(
        args.input,
        vtype_files=args.vtypes or (),
        default_length=args.length,
        front_bumper=args.front_bumper,
    )
    _write_import(result, args.out, f"SUMO FCD {args.input}")
    return 0


# ---------------------------------------------------------------------------- parser
def build_parser() -> _Parser:
    """The argument parser of every sub-command."""
    parser = _Parser(
        prog="roundabout",
        description="Record SUMO roundabout traffic; estimate, segment and forecast every car "
        "in trajectory files; train and evaluate ego agents. The contract: docs/cli.md.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    parser.commands = sub.choices

    p = sub.add_parser("record", help="record SUMO ground-truth tracks to CSV")
    p.add_argument("--scenario", help="shipped scenario name (default: paper)")
    p.add_argument("--net", help="or: your own SUMO .net.xml with a roundabout")
    p.add_argument("--routes", help="routes for --net (default: generated from the topology)")
    p.add_argument("--seconds", type=_positive_float, required=True, help="simulated time, s")
    p.add_argument("--seed", type=_seed, required=True, help="random seed (same seed, same CSV)")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument("--density", default="medium", help="light | medium | dense (default medium)")
    p.add_argument("--step", type=_positive_float, default=0.1, help="SUMO step, s (default 0.1)")
    p.add_argument(
        "--backend", choices=["libsumo", "traci"], default="libsumo",
        help="SUMO in this process (libsumo, default) or over a socket (traci)",
    )  # fmt: skip
    p.add_argument("--plot", help="also write a picture of the tracks (PNG, SVG, PDF)")
    p.add_argument(
        "--indicator", action="store_true",
        help="also write the indicator column: SUMO's turn signals (none, right, left)",
    )  # fmt: skip
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("noisify", help="add the paper's measurement noise (eq. 14)")
    p.add_argument("input", help="trajectory CSV")
    p.add_argument("--xy-std", type=_non_negative_float, default=0.5, help="position std, m")
    p.add_argument("--heading-std", type=_non_negative_float, default=0.5, help="heading std, rad")
    p.add_argument("--seed", type=_seed, required=True, help="noise seed (same seed, same CSV)")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument(
        "--indicator-compliance", type=_probability, metavar="P",
        help="sense the indicator column: share of drivers who signal, drawn per track "
        "(default 0.5 once any --indicator-* is given; none given: indicators copied)",
    )  # fmt: skip
    p.add_argument(
        "--indicator-miss", type=_probability, metavar="P",
        help="P(a lit indicator is missed) per row (default 0.2 when sensing)",
    )  # fmt: skip
    p.add_argument(
        "--indicator-false", type=_probability, metavar="P",
        help="P(a dark indicator is seen lit) per row (default 0.02 when sensing)",
    )  # fmt: skip
    p.set_defaults(func=cmd_noisify)

    p = sub.add_parser("estimate", help="UKF state estimates (with std columns) of every track")
    p.add_argument("input", help="trajectory CSV of measurements (track_id,time,x,y,heading)")
    p.add_argument("--out", required=True, help="output CSV")
    p.add_argument("--map", help="SUMO .net.xml, lanelet2 .osm_xy/.osm or JSON: map-aided filter")
    p.add_argument("--xy-std", type=_positive_float, default=0.5, help="position noise std, m")
    p.add_argument(
        "--heading-std", type=_positive_float, default=0.5, help="heading noise std, rad"
    )
    p.add_argument("--smooth", action="store_true", help="offline: RTS-smooth each whole track")
    p.add_argument(
        "--filter", choices=["imm", "ukf"], default="imm",
        help="imm: the tuned IMM of CTRV UKFs (default); ukf: the paper's single CTRV UKF",
    )  # fmt: skip
    p.set_defaults(func=cmd_estimate)

    p = sub.add_parser("segment", help="CHAMP policy (lane_keep/merge) and change points per row")
    p.add_argument("input", help="trajectory CSV (raw measurements unless --no-filter)")
    p.add_argument(
        "--map", required=True, help="SUMO .net.xml, lanelet2 .osm_xy/.osm or JSON geometry"
    )
    p.add_argument("--out", required=True, help="output CSV: the input rows + policy, changepoint")
    p.add_argument("--no-filter", action="store_true", help="segment the input as it is")
    p.add_argument("--causal", action="store_true", help="causal map-aided filter, not smoothed")
    p.add_argument("--online", action="store_true", help="add online_policy/online_probability")
    p.add_argument("--no-map-aid", action="store_true", help="--causal: filter without the map")
    p.set_defaults(func=cmd_segment)

    p = sub.add_parser("forecast", help="future route hypotheses of every track")
    p.add_argument("input", help="trajectory CSV of measurements (estimates with --no-filter)")
    p.add_argument(
        "--map", required=True, help="SUMO .net.xml, lanelet2 .osm_xy/.osm or JSON geometry"
    )
    p.add_argument("--horizon", type=_positive_float, default=3.0, help="s ahead (<= 5)")
    p.add_argument("--every", type=_positive_float, default=1.0, help="s between forecasts")
    p.add_argument("--out", required=True, help="track_id,t0,hypothesis,probability,time,x,y")
    p.add_argument(
        "--model", choices=["policy", "ctrv", "cv"], default="policy",
        help="policy: route hypotheses along the map (default); ctrv or cv: one extrapolation",
    )  # fmt: skip
    p.add_argument("--no-filter", action="store_true", help="input holds estimates already")
    p.add_argument("--spread", action="store_true", help="add std_x, std_y, cov_xy columns")
    p.add_argument("--no-map-aid", action="store_true", help="filter without the map")
    p.set_defaults(func=cmd_forecast)

    p = sub.add_parser("demo", help="traffic through tracker, CHAMP and forecasts; a picture")
    p.add_argument("--scenario", default="paper", help="shipped scenario (default paper)")
    p.add_argument(
        "--seconds", type=_positive_float, default=120.0, help="simulated time, s (default 120)"
    )
    p.add_argument("--seed", type=_seed, default=1, help="traffic and noise seed (default 1)")
    p.add_argument("--out", default="out/demo.png", help="picture file (default out/demo.png)")
    p.add_argument(
        "--episode",
        default="out/episode.gif",
        help="an env episode of the scripted agent: .gif, .mp4 (ffmpeg) or a "
        "folder of PNG frames; 'none' to skip (default out/episode.gif)",
    )
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("train", help="train a stable-baselines3 agent (needs the rl extra)")
    p.add_argument("--algo", choices=["ppo", "sac", "dqn"], default="ppo", help="(default ppo)")
    p.add_argument(
        "--obs-mode", choices=["truth", "measured", "predicted"], default="predicted",
        help="what the agent observes (default predicted)",
    )  # fmt: skip
    p.add_argument(
        "--timesteps", type=_int_at_least(0), default=100_000,
        help="environment steps of reinforcement learning (default 100000; 0 only with "
        "--imitate); PPO rounds it up to whole rollouts of n_steps x n_envs (512)",
    )  # fmt: skip
    p.add_argument("--n-envs", type=_int_at_least(1), default=2, help="one process each")
    p.add_argument("--seed", type=_seed, default=0, help="training seed (default 0)")
    p.add_argument("--out", required=True, help="run directory, e.g. runs/ppo-predicted")
    p.add_argument("--env", default="Roundabout-v0", help="registered id (default Roundabout-v0)")
    p.add_argument(
        "--env-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env option, repeatable (e.g. density=dense)",
    )
    p.add_argument("--eval-every", type=_int_at_least(0), default=10_000, help="steps; 0: none")
    p.add_argument(
        "--eval-episodes", type=_int_at_least(1), default=10, help="per evaluation (default 10)"
    )
    p.add_argument(
        "--checkpoint-every", type=_int_at_least(0), default=10_000,
        help="steps between checkpoints (default 10000; 0: none)",
    )  # fmt: skip
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument(
        "--engine", choices=["sb3", "rllib"], default="sb3",
        help="stable-baselines3 (default) or Ray RLlib (ppo; needs the ray extra)",
    )  # fmt: skip
    p.add_argument(
        "--ray-address", default=None, metavar="ADDRESS",
        help="--engine rllib: the Ray cluster to join (default: RAY_ADDRESS, else a local Ray)",
    )  # fmt: skip
    p.add_argument(
        "--imitate", default=None, metavar="TEACHER",
        help="begin with DAgger from a scripted agent (scripted-predictive, scripted-cv, "
        "cautious), then --timesteps of RL (0: imitation only); ppo and dqn",
    )  # fmt: skip
    p.add_argument(
        "--imitation-rounds", type=_int_at_least(1), default=None,
        help="DAgger rounds, the first driven by the teacher (default 4; with --init-from "
        "the start run's policy drives from the first)",
    )  # fmt: skip
    p.add_argument(
        "--imitation-episodes", type=_int_at_least(1), default=None,
        help="episodes per DAgger round (default 60)",
    )  # fmt: skip
    p.add_argument(
        "--hyperparameter", action="append", default=[], metavar="KEY=VALUE",
        help="an algorithm setting over the defaults, repeatable; values are JSON (e.g. "
        'learning_rate=3e-5, policy_kwargs={"net_arch": [256, 256]})',
    )  # fmt: skip
    p.add_argument(
        "--init-from", default=None, metavar="RUN",
        help="start from this run's weights (same algorithm and observation mode), e.g. a "
        "pooled DAgger fit of scripts/fit_imitation.py",
    )  # fmt: skip
    p.add_argument(
        "--no-progress", action="store_true", help="no progress bar (nor DAgger round lines)"
    )
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="agents on paired seeds: rates, times, safety")
    p.add_argument(
        "--agent",
        action="append",
        required=True,
        help="scripted-predictive, scripted-cv, cautious or a model path; repeatable",
    )
    p.add_argument(
        "--episodes", type=_int_at_least(1), default=None, help="seeds 0..N-1 (default 100)"
    )
    p.add_argument("--seeds", type=_seed_list, default=None, help="e.g. 0-199 or 3,7,9")
    p.add_argument(
        "--obs-mode",
        choices=["truth", "measured", "predicted"],
        default=None,
        help="override each agent's own mode (scripted agents only)",
    )
    p.add_argument(
        "--env",
        default=None,
        help="registered id (default Roundabout-v0; a trained model: the id it was trained on)",
    )
    p.add_argument(
        "--env-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env option, repeatable (e.g. net_file=my.net.xml); a model keeps its own others",
    )
    p.add_argument(
        "--workers", type=_int_at_least(1), default=None,
        help="processes (default 2), or Ray actors (default: one per CPU of the cluster)",
    )  # fmt: skip
    p.add_argument(
        "--ray", nargs="?", const="", default=None, metavar="ADDRESS",
        help="episodes as Ray actors: on the cluster at ADDRESS, or RAY_ADDRESS's, "
        "else a local Ray (needs the ray extra)",
    )  # fmt: skip
    p.add_argument("--json", help="write the results here")
    p.add_argument("--plot", help="bar chart of the comparison (PNG, SVG, PDF)")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("plot", help="draw the net and the tracks coloured by policy")
    p.add_argument("input", help="trajectory CSV")
    p.add_argument("--map", help="SUMO .net.xml, lanelet2 .osm_xy/.osm or JSON geometry")
    p.add_argument("--scenario", default="paper", help="shipped scenario, when no --map")
    p.add_argument("--out", required=True, help="picture file (PNG, SVG, PDF)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("scenarios", help="list the shipped scenarios")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("map", help="summarise a map; --json exports its geometry")
    p.add_argument("map", help="SUMO .net.xml, lanelet2 .osm_xy/.osm or JSON geometry")
    p.add_argument("--json", help="write the JSON geometry here")
    p.set_defaults(func=cmd_map)

    p = sub.add_parser("net", help="make SUMO nets: net from-osm converts an OSM extract")
    net_sub = p.add_subparsers(
        dest="group_command", metavar="COMMAND", required=True, parser_class=_Parser
    )
    p.commands = net_sub.choices
    q = net_sub.add_parser(
        "from-osm", help="a SUMO net with a roundabout from an OpenStreetMap extract"
    )
    q.add_argument("input", help="OpenStreetMap XML extract (.osm), e.g. exported from osm.org")
    q.add_argument("--out", required=True, help="SUMO net to write (.net.xml or .net.xml.gz)")
    q.add_argument(
        "--roundabout", metavar="WAY",
        help="OSM way id of the ring to use when the extract has several "
        "(default: the first tagged junction=roundabout)",
    )  # fmt: skip
    q.set_defaults(func=cmd_net_from_osm)

    p = sub.add_parser(
        "import", help="recorded datasets (INTERACTION, rounD) and SUMO FCD to a trajectory CSV"
    )
    import_sub = p.add_subparsers(
        dest="group_command", metavar="FORMAT", required=True, parser_class=_Parser
    )
    p.commands = import_sub.choices
    q = import_sub.add_parser(
        "interaction", help="INTERACTION (DR v1.0) vehicle_tracks_NNN.csv files, into one CSV"
    )
    q.add_argument("input", nargs="+", metavar="FILE", help="vehicle_tracks_NNN.csv files")
    q.add_argument("--out", required=True, help="output trajectory CSV")
    q.set_defaults(func=cmd_import_interaction)
    q = import_sub.add_parser("round", help="rounD recordings (XX_tracks.csv and meta files)")
    q.add_argument("input", metavar="RECORDING_DIR", help="folder of the XX_*.csv files")
    q.add_argument("--out", required=True, help="output trajectory CSV")
    q.add_argument(
        "--recording", action="append", metavar="ID",
        help="recording to import (e.g. 02), repeatable (default: all, of one location)",
    )  # fmt: skip
    q.add_argument("--map", help="the location's lanelet2 map (rounD's maps/lanelets/.../*.osm)")
    q.add_argument("--map-out", help="where to write --map in the tracks' frame (.osm_xy)")
    q.set_defaults(func=cmd_import_round)
    q = import_sub.add_parser("sumo-fcd", help="SUMO's --fcd-output XML, as vehicle centres")
    q.add_argument("input", metavar="FCD", help="the FCD file (sumo --fcd-output FCD.xml)")
    q.add_argument("--out", required=True, help="output trajectory CSV")
    q.add_argument(
        "--vtypes", nargs="+", metavar="FILE",
        help="route/additional files with the vType definitions (their lengths)",
    )  # fmt: skip
    q.add_argument(
        "--length", type=_positive_float, default=5.0,
        help="length (m) of vehicles neither the FCD nor a vType gives (default 5, SUMO's)",
    )  # fmt: skip
    q.add_argument(
        "--front-bumper", action="store_true",
        help="keep SUMO's front-bumper positions (no conversion to the centre)",
    )  # fmt: skip
    q.set_defaults(func=cmd_import_sumo_fcd)
    return parser


#: Options that name files a command reads, and files it writes.
_INPUT_OPTIONS = ("input", "map", "vtypes", "routes", "net")
_OUTPUT_OPTIONS = ("out", "json", "map_out", "plot")


def _check_distinct_paths(args: argparse.Namespace) -> None:
    """A CliError when an output is one of the inputs, or two outputs are one file.

    Writing over an input loses it (a raw dataset file given as ``--out``); two outputs
    on one path lose the first.
    """
    import os

    def paths(names: Sequence[str]) -> list[tuple[str, str]]:
        found = []
        for name in names:
            value = getattr(args, name, None)
            for v in value if isinstance(value, list) else [value]:
                if isinstance(v, str) and v:
                    found.append((name, v))
        return found

    def same(a: str, b: str) -> bool:
        try:
            return os.path.samefile(a, b)
        except OSError:
            return os.path.realpath(a) == os.path.realpath(b)

    outputs = paths(_OUTPUT_OPTIONS)
    for out_name, out in outputs:
        for in_name, src in paths(_INPUT_OPTIONS):
            if same(out, src):
                raise CliError(f"{out}: --{out_name.replace('_', '-')} is also the "
                               f"{'input' if in_name == 'input' else '--' + in_name} file; "
                               "writing it would destroy what is read")  # fmt: skip
    for i, (a_name, a) in enumerate(outputs):
        for b_name, b in outputs[i + 1 :]:
            if same(a, b):
                raise CliError(f"{a}: --{a_name.replace('_', '-')} and "
                               f"--{b_name.replace('_', '-')} are the same file")  # fmt: skip


def run_script(main: Callable[[], None], script: str) -> None:
    """Run a ``scripts/*.py`` ``main``, its bad input one line with status 2.

    A ``SystemExit`` with a message becomes ``SCRIPT: error: MESSAGE`` on stderr and exit
    status 2, as ``roundabout``'s own (docs/cli.md).
    """
    try:
        main()
    except SystemExit as exc:
        if isinstance(exc.code, str):
            print(f"{Path(script).name}: error: {exc.code}", file=sys.stderr)
            raise SystemExit(2) from None
        raise


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``roundabout`` console script."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    command = parser.commands[args.command]
    prog = f"roundabout {args.command}"
    if getattr(args, "group_command", None):  # a group's command: roundabout net from-osm
        command = command.commands[args.group_command]  # type: ignore[attr-defined]
        prog += f" {args.group_command}"
    if extra:  # named by the command they were given to, as every other error
        command.error(f"unrecognized arguments: {' '.join(extra)}")
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        _check_distinct_paths(args)
        return func(args)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if not isinstance(exc, user_error_types()):
            raise  # a bug: Python prints the whole traceback, exit status 1
        message = " ".join(str(exc).split("\n"))
        print(f"{prog}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
