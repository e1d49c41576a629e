"""Record one episode of an agent as an animation (the demo's second half).

Frames come from the env's ``rgb_array`` rendering. A ``.gif`` is written with Pillow
(matplotlib's own dependency, so always there), an ``.mp4`` with ffmpeg, and a path
without a suffix is a directory of numbered PNG frames. :func:`record_episode` checks the
path before driving anything (:func:`check_episode_path`): an ``.mp4`` without ffmpeg on
the PATH, or another suffix, is an :class:`EpisodeError`. Files appear complete or not at
all.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.scripted import AGENTS, DEFAULT_OBS_MODE

#: The episode formats, by suffix ("" is a directory of PNG frames).
FORMATS = {".gif": "GIF (Pillow)", ".mp4": "MP4 (ffmpeg)", "": "a directory of PNG frames"}


class EpisodeError(ValueError):
    """An episode that cannot be recorded as asked (the path's format, ffmpeg, the agent)."""


def check_episode_path(path: str | Path) -> None:
    """Refuse, before any work, an episode path that could not be written as asked.

    Raises:
        EpisodeError: ``.mp4`` without ffmpeg on the PATH, or a suffix other than
            ``.gif``, ``.mp4`` or none (a directory); the message names the path.
        OutputPathError: the file's directory does not exist or is not writable.
    """
    from predictor.tracks import check_writable

    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in FORMATS:
        raise EpisodeError(
            f"{p}: unknown episode format {p.suffix!r}; use .gif, .mp4 (needs ffmpeg) or a "
            "directory (a path without a suffix) for PNG frames"
        )
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise EpisodeError(
            f"{p}: writing an MP4 needs ffmpeg, which is not on the PATH; install ffmpeg, or "
            "write a .gif or a directory of PNG frames (a path without a suffix) instead"
        )
    if suffix:
        check_writable(p)
    elif p.exists() and not p.is_dir():
        raise EpisodeError(f"{p}: exists and is not a directory (PNG frames need a directory)")
    elif not p.exists():
        check_writable(p)  # its parent must exist and be writable


@dataclass(frozen=True)
class EpisodeRecording:
    """What was recorded."""

    path: Path
    frames: int
    outcome: str
    seconds: float
    route: tuple[int, int]


def record_episode(
    path: str | Path,
    agent: str = "scripted-predictive",
    env_id: str = "Roundabout-v0",
    seed: int = 1,
    max_frames: int = 120,
) -> EpisodeRecording:
    """Drive one episode with a scripted ``agent`` and write its frames to ``path``.

    Raises:
        EpisodeError: Unknown agent, or a path that cannot be written as asked
            (:func:`check_episode_path`); both before the episode is driven.
    """
    if agent not in AGENTS:
        raise EpisodeError(f"unknown scripted agent {agent!r}; use one of {sorted(AGENTS)}")
    check_episode_path(path)
    import roundabout_env  # noqa: F401  (registers the ids)

    env = gym.make(env_id, obs_mode=DEFAULT_OBS_MODE[agent], render_mode="rgb_array")
    with closing(env):
        policy = AGENTS[agent].for_env(env)
        obs, info = env.reset(seed=seed)
        t0 = info["time"]
        frames: list[Any] = [env.render()]
        outcome = "timeout"
        while len(frames) < max_frames:
            obs, _, term, trunc, info = env.step(policy.act(obs, info))
            frames.append(env.render())
            if term or trunc:
                outcome = (
                    "collision"
                    if info["collision"]
                    else "success"
                    if info["is_success"]
                    else "timeout"
                )
                break
        fps = env.metadata["render_fps"]
    written = write_frames([f for f in frames if f is not None], Path(path), fps)
    return EpisodeRecording(written, len(frames), outcome, info["time"] - t0, info["route"])


def write_frames(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """Write RGB frames as GIF, MP4 (ffmpeg) or a directory of PNGs; returns what was written.

    This low-level writer still falls back to PNG frames for an ``.mp4`` without ffmpeg;
    :func:`record_episode` refuses that case up front (:func:`check_episode_path`).
    """
    from PIL import Image

    suffix = path.suffix.lower()
    if suffix == ".gif":
        from predictor.tracks import atomic_output

        images = [Image.fromarray(f) for f in frames]
        with atomic_output(path, mode="wb") as handle:
            images[0].save(
                handle,
                format="GIF",
                save_all=True,
                append_images=images[1:],
                duration=round(1000 / fps),
                loop=0,
            )
        return path
    if suffix == ".mp4" and shutil.which("ffmpeg") is not None:
        return _write_mp4(frames, path, fps)
    folder = path.with_suffix("") if suffix else path
    folder.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        Image.fromarray(f).save(folder / f"frame_{i:04d}.png")
    return folder


def _write_mp4(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    h, w = frames[0].shape[:2]
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        part = Path(tmp) / path.name
        cmd = [
            "ffmpeg",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{w}x{h}",
            "-r",
            str(fps),
            "-i",
            "-",
            "-pix_fmt",
            "yuv420p",
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            str(part),
        ]
        proc = subprocess.run(
            cmd, input=b"".join(f.tobytes() for f in frames), capture_output=True, check=False
        )
        if proc.returncode != 0:
            tail = " ".join(proc.stderr.decode(errors="replace").split())[-300:]
            raise EpisodeError(f"{path}: ffmpeg could not write it: {tail}")
        part.replace(path)
    return path


def describe(rec: EpisodeRecording, agent: str = "scripted-predictive") -> str:
    """One line for the demo's summary."""
    return (
        f"episode ({agent}, route {rec.route[0]}->{rec.route[1]}): {rec.outcome} "
        f"after {rec.seconds:.1f} s, {rec.frames} frames -> {rec.path}"
    )


__all__ = [
    "FORMATS",
    "EpisodeError",
    "EpisodeRecording",
    "check_episode_path",
    "describe",
    "record_episode",
    "write_frames",
]
