import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from predictor.roadmap import load_map
from predictor.tracks import read_tracks, write_tracks
from roundabout_env.scenarios import get_scenario

from .test_roadmap import _plain_net


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "agents.cli", *args], capture_output=True, text=True, check=False
    )


def _one_error_line(res: subprocess.CompletedProcess[str], *words: str) -> None:
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    for w in words:
        assert w in lines[0], lines[0]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "tracks.csv"
    res = run("record", "--scenario", "paper", "--seconds", "90", "--seed", "1", "--out", str(out),
              "--plot", str(out.with_suffix(".png")))  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "complete passages" in res.stdout
    return out


def test_record_writes_the_design_csv_and_a_picture(recorded: Path) -> None:
    header = recorded.read_text().splitlines()[0]
    assert header == "track_id,time,x,y,heading,speed,yaw_rate,lane_id,policy"
    assert recorded.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    tracks = read_tracks(recorded)
    assert set(tracks.policy) == {"lane_keep", "merge"}


def test_record_same_seed_is_byte_identical_other_seed_differs(
    recorded: Path, tmp_path: Path
) -> None:
    again, other = tmp_path / "again.csv", tmp_path / "other.csv"
    assert (
        run(
            "record", "--scenario", "paper", "--seconds", "90", "--seed", "1", "--out", str(again)
        ).returncode
        == 0
    )
    assert (
        run(
            "record", "--scenario", "paper", "--seconds", "90", "--seed", "2", "--out", str(other)
        ).returncode
        == 0
    )
    assert again.read_bytes() == recorded.read_bytes()
    assert other.read_bytes() != recorded.read_bytes()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--scenario", "nope", "--seconds", "10"], ["unknown scenario 'nope'", "paper"]),
        (["--scenario", "paper", "--seconds", "-5"], ["--seconds", "positive"]),
        (["--scenario", "paper", "--seconds", "abc"], ["--seconds", "not a number"]),
        (["--scenario", "paper", "--seconds", "10", "--density", "heavy"], ["density 'heavy'"]),
    ],
)
def test_record_bad_input_is_one_clear_line_and_no_file(
    tmp_path: Path, args: list[str], words: list[str]
) -> None:
    out = tmp_path / "t.csv"
    res = run("record", *args, "--seed", "1", "--out", str(out))
    _one_error_line(res, *words)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_record_refuses_an_unwritable_output_before_simulating(tmp_path: Path) -> None:
    res = run("record", "--scenario", "paper", "--seconds", "10", "--seed", "1",
              "--out", str(tmp_path / "missing" / "t.csv"))  # fmt: skip
    _one_error_line(res, "missing", "does not exist")
    res = run(
        "record", "--scenario", "paper", "--seconds", "10", "--seed", "1", "--out", str(tmp_path)
    )
    _one_error_line(res, "directory")


def test_record_on_a_net_without_roundabout_keeps_the_old_output(tmp_path: Path) -> None:
    net = _plain_net(tmp_path)
    out = tmp_path / "t.csv"
    out.write_text("precious\n")
    res = run("record", "--net", str(net), "--seconds", "10", "--seed", "1", "--out", str(out))
    _one_error_line(res, "no roundabout")
    assert out.read_text() == "precious\n"


def test_record_on_a_users_own_net_generates_its_traffic(tmp_path: Path) -> None:
    out = tmp_path / "t.csv"
    res = run("record", "--net", str(get_scenario("three-arm").net_file), "--seconds", "60",
              "--seed", "3", "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert len(read_tracks(out).track_ids()) > 3


def test_noisify_adds_the_papers_noise(recorded: Path, tmp_path: Path) -> None:
    out = tmp_path / "noisy.csv"
    res = run("noisify", str(recorded), "--seed", "4", "--out", str(out))
    assert res.returncode == 0, res.stderr
    clean, noisy = read_tracks(recorded), read_tracks(out)
    assert len(clean) == len(noisy)
    assert np.std(noisy.x - clean.x) == pytest.approx(0.5, rel=0.05)
    assert np.std(noisy.y - clean.y) == pytest.approx(0.5, rel=0.05)
    dh = np.angle(np.exp(1j * (noisy.heading - clean.heading)))
    assert np.std(dh) == pytest.approx(0.5, rel=0.05)
    np.testing.assert_array_equal(noisy.speed, clean.speed)  # truth columns kept
    again = tmp_path / "again.csv"
    assert run("noisify", str(recorded), "--seed", "4", "--out", str(again)).returncode == 0
    assert again.read_bytes() == out.read_bytes()


def test_noisify_bad_input_names_file_line_and_column(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("track_id,time,x,y,heading\n1,0.0,1.0,2.0,0.1\n1,0.1,oops,2.0,0.1\n")
    out = tmp_path / "out.csv"
    _one_error_line(
        run("noisify", str(bad), "--seed", "1", "--out", str(out)), "bad.csv", "line 3", "'x'"
    )
    assert not out.exists()
    _one_error_line(
        run("noisify", str(tmp_path / "none.csv"), "--seed", "1", "--out", str(out)), "none.csv"
    )
    _one_error_line(
        run("noisify", str(bad), "--seed", "1", "--xy-std", "-1", "--out", str(out)), "--xy-std"
    )


def test_plot_and_map_commands(recorded: Path, tmp_path: Path) -> None:
    geo = tmp_path / "paper.json"
    res = run("map", str(get_scenario("paper").net_file), "--json", str(geo))
    assert res.returncode == 0, res.stderr
    assert "ring radius 25.00 m" in res.stdout and "4 arms" in res.stdout
    assert json.loads(geo.read_text())["ring_radius"] == pytest.approx(25.0, abs=0.01)
    pic = tmp_path / "p.png"
    res = run("plot", str(recorded), "--map", str(geo), "--out", str(pic))
    assert res.returncode == 0, res.stderr
    assert pic.stat().st_size > 10_000
    _one_error_line(run("plot", str(recorded), "--out", str(tmp_path / "p.xyz")), "unknown format")
    assert not (tmp_path / "p.xyz").exists()
    _one_error_line(
        run("plot", str(recorded), "--map", str(tmp_path / "no.json"), "--out", str(pic)),
        "not found",
    )


def test_estimate_writes_estimates_and_stds(recorded: Path, tmp_path: Path) -> None:
    noisy, est = tmp_path / "noisy.csv", tmp_path / "est.csv"
    assert run("noisify", str(recorded), "--seed", "4", "--out", str(noisy)).returncode == 0
    res = run(
        "estimate", str(noisy), "--out", str(est), "--map", str(get_scenario("paper").net_file)
    )
    assert res.returncode == 0, res.stderr
    header = est.read_text().splitlines()[0].split(",")
    assert header[:7] == ["track_id", "time", "x", "y", "heading", "speed", "yaw_rate"]
    assert {"std_x", "std_y", "std_heading", "std_speed", "std_yaw_rate"} <= set(header)
    clean, out = read_tracks(recorded), read_tracks(est)
    assert len(out) == len(clean)
    err = np.hypot(out.x - clean.x, out.y - clean.y)
    meas = np.hypot(read_tracks(noisy).x - clean.x, read_tracks(noisy).y - clean.y)
    assert np.mean(err) < 0.6 * np.mean(meas)
    smooth = tmp_path / "smooth.csv"
    assert run("estimate", str(noisy), "--out", str(smooth), "--smooth").returncode == 0
    s = read_tracks(smooth)
    assert np.mean(np.hypot(s.x - clean.x, s.y - clean.y)) < np.mean(err)


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ("1,0.0,1,2,0.1\n1,0.1,nan,2,0.1\n", ["line 3", "'x'"]),
        ("1,0.0,1,2,0.1\n1,0.2,1,2,0.1\n1,0.1,1,2,0.1\n", ["line 4", "time"]),
        ("1,0.0,1,2,0.1\n1,0.1,1,2,0.1\n1,0.25,1,2,0.1\n", ["line 4", "non-uniform"]),
        ("1,0.0,1,2,0.1\n1,0.1,1,2,0.1\n1,0.2,1,2,0.1\n", ["track '1'", "too short"]),
    ],
)
def test_estimate_bad_input_is_one_line(tmp_path: Path, body: str, words: list[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("track_id,time,x,y,heading\n" + body)
    out = tmp_path / "est.csv"
    _one_error_line(run("estimate", str(bad), "--out", str(out)), "bad.csv", *words)
    assert not out.exists()


def test_segment_writes_policy_and_changepoints(recorded: Path, tmp_path: Path) -> None:
    noisy, seg = tmp_path / "noisy.csv", tmp_path / "seg.csv"
    assert run("noisify", str(recorded), "--seed", "5", "--out", str(noisy)).returncode == 0
    net = str(get_scenario("paper").net_file)
    res = run("segment", str(noisy), "--map", net, "--out", str(seg))
    assert res.returncode == 0, res.stderr
    header = seg.read_text().splitlines()[0].split(",")
    assert header[:5] == ["track_id", "time", "x", "y", "heading"]
    assert {"policy", "changepoint", "true_policy"} <= set(header)
    out = read_tracks(seg)
    agree = np.mean(out.policy == out.extra["true_policy"])
    assert agree > 0.9
    first_rows = [idx[0] for _, idx in out.groups()]
    assert np.all(out.extra["changepoint"][first_rows].astype(float) == 1)
    res = run("segment", str(recorded), "--map", net, "--out", str(tmp_path / "s2.csv"),
              "--no-filter", "--online")  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "online_probability" in (tmp_path / "s2.csv").read_text().splitlines()[0]


def test_segment_bad_input(recorded: Path, tmp_path: Path) -> None:
    out = tmp_path / "seg.csv"
    plain = _plain_net(tmp_path)
    _one_error_line(
        run("segment", str(recorded), "--map", str(plain), "--out", str(out)), "no roundabout"
    )
    short = tmp_path / "short.csv"
    short.write_text("track_id,time,x,y,heading\n1,0.0,1,2,0.1\n")
    net = str(get_scenario("paper").net_file)
    _one_error_line(run("segment", str(short), "--map", net, "--out", str(out), "--no-filter"),
                    "short.csv")  # fmt: skip
    assert not out.exists()


def test_forecast_writes_hypotheses_whose_probabilities_sum_to_one(
    recorded: Path, tmp_path: Path
) -> None:
    noisy, fc = tmp_path / "noisy.csv", tmp_path / "fc.csv"
    assert run("noisify", str(recorded), "--seed", "6", "--out", str(noisy)).returncode == 0
    net = str(get_scenario("paper").net_file)
    res = run(
        "forecast", str(noisy), "--map", net, "--horizon", "2", "--every", "1", "--out", str(fc)
    )
    assert res.returncode == 0, res.stderr
    lines = fc.read_text().splitlines()
    assert lines[0] == "track_id,t0,hypothesis,probability,time,x,y"
    sums: dict[tuple[str, str], dict[str, float]] = {}
    for line in lines[1:]:
        tid, t0, hyp, p, t, _x, _y = line.split(",")
        sums.setdefault((tid, t0), {})[hyp] = float(p)
        assert 0 < float(t) - float(t0) <= 2.0 + 1e-9
    assert sums and all(abs(sum(v.values()) - 1) < 1e-5 for v in sums.values())
    bad = run(
        "forecast", str(noisy), "--map", net, "--horizon", "9", "--out", str(tmp_path / "x.csv")
    )
    _one_error_line(bad, "at most 5 s")
    assert not (tmp_path / "x.csv").exists()


def test_demo_prints_the_stack_summary_and_writes_a_picture(tmp_path: Path) -> None:
    pic, gif = tmp_path / "demo.png", tmp_path / "episode.gif"
    res = run("demo", "--seconds", "40", "--seed", "3", "--out", str(pic), "--episode", str(gif))
    assert res.returncode == 0, res.stderr
    assert "episode (scripted-predictive, route" in res.stdout
    assert gif.read_bytes()[:6] == b"GIF89a"
    assert "tracker (map-aided IMM of CTRV UKFs): mean position error" in res.stdout
    assert "CHAMP" in res.stdout and "forecasts:" in res.stdout
    err = float(res.stdout.split("mean position error ")[1].split(" m")[0])
    assert 0.05 < err < 0.5
    assert pic.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    _one_error_line(
        run("demo", "--seconds", "10", "--out", str(tmp_path / "no" / "x.png")), "does not exist"
    )
    _one_error_line(  # an unwritable episode path fails before any work
        run("demo", "--out", str(pic), "--episode", str(tmp_path / "no" / "e.gif")),
        "does not exist",
    )


# ------------------------------------------------------------- user errors against bugs
def test_every_listed_user_error_type_exists() -> None:
    import importlib

    from agents.cli import USER_ERRORS, CliError, user_error_types

    for module, names in USER_ERRORS.items():
        mod = importlib.import_module(module)
        for name in names:
            cls = getattr(mod, name)
            assert isinstance(cls, type) and issubclass(cls, Exception), (module, name)
            assert cls in user_error_types()
    assert CliError in user_error_types()


@pytest.mark.parametrize(
    "error",
    [ZeroDivisionError("division by zero"), KeyError("lane"), ValueError("plain"), OSError(5, "x")],
)
def test_an_unexpected_exception_is_not_turned_into_a_user_error(
    error: Exception, monkeypatch: pytest.MonkeyPatch
) -> None:
    import agents.cli as cli

    def broken(args: object) -> int:
        raise error

    monkeypatch.setattr(cli, "cmd_scenarios", broken)
    with pytest.raises(type(error)):
        cli.main(["scenarios"])


def test_a_bug_prints_its_traceback_and_exits_non_zero() -> None:
    code = (
        "import agents.cli as cli\n"
        "def broken(args):\n"
        "    return {}['no such key']\n"
        "cli.cmd_scenarios = broken\n"
        "raise SystemExit(cli.main(['scenarios']))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 1, res.stderr
    assert "Traceback (most recent call last)" in res.stderr
    assert "in broken" in res.stderr and "KeyError: 'no such key'" in res.stderr
    assert "roundabout scenarios: error" not in res.stderr


def test_missing_and_unreadable_inputs_name_the_path(tmp_path: Path) -> None:
    net = str(get_scenario("paper").net_file)
    out = tmp_path / "out.csv"
    missing = tmp_path / "missing.csv"
    for args in (
        ["estimate", str(missing), "--out", str(out)],
        ["segment", str(missing), "--map", net, "--out", str(out)],
        ["forecast", str(missing), "--map", net, "--out", str(out)],
        ["plot", str(missing), "--out", str(tmp_path / "p.png")],
    ):
        _one_error_line(run(*args), "missing.csv", "not found")
    _one_error_line(run("estimate", str(tmp_path), "--out", str(out)), "is a directory")
    _one_error_line(run("map", str(tmp_path / "no.net.xml")), "no.net.xml", "not found")
    res = run("record", "--net", str(tmp_path / "no.net.xml"), "--seconds", "5", "--seed", "1",
              "--out", str(out))  # fmt: skip
    _one_error_line(res, "no.net.xml", "not found")
    res = run("record", "--net", net, "--routes", str(tmp_path / "no.rou.xml"), "--seconds", "5",
              "--seed", "1", "--out", str(out))  # fmt: skip
    _one_error_line(res, "no.rou.xml", "not found")
    assert list(tmp_path.iterdir()) == []


def test_outputs_in_a_missing_directory_or_of_an_unknown_format_fail_first(
    recorded: Path, tmp_path: Path
) -> None:
    net = str(get_scenario("paper").net_file)
    nowhere = tmp_path / "nowhere"
    for args in (
        ["noisify", str(recorded), "--seed", "1", "--out", str(nowhere / "n.csv")],
        ["estimate", str(recorded), "--out", str(nowhere / "e.csv")],
        ["segment", str(recorded), "--map", net, "--out", str(nowhere / "s.csv")],
        ["forecast", str(recorded), "--map", net, "--out", str(nowhere / "f.csv")],
        ["map", net, "--json", str(nowhere / "m.json")],
        ["evaluate", "--agent", "cautious", "--episodes", "1", "--json", str(nowhere / "e.json")],
    ):
        _one_error_line(run(*args), "nowhere", "does not exist")
    res = run("record", "--scenario", "paper", "--seconds", "5", "--seed", "1",
              "--out", str(tmp_path / "t.csv"), "--plot", str(tmp_path / "t.xyz"))  # fmt: skip
    _one_error_line(res, "unknown format 'xyz'")
    res = run("evaluate", "--agent", "cautious", "--episodes", "1", "--plot", str(tmp_path / "e.x"))
    _one_error_line(res, "unknown format 'x'")
    assert list(tmp_path.iterdir()) == []


def test_forecast_no_filter_derives_speed_and_yaw_rate_from_clean_tracks(tmp_path: Path) -> None:
    """Recorded tracks have no yaw_rate: --no-filter derives it (and the speed) causally.

    A car on the paper ring's radius at 8 m/s: the CTRV forecasts (which use both) from
    the file without the two columns equal those from the same file with them written in
    by hand (the chord speed and the constant yaw rate), from the second row on.
    """
    road = load_map(get_scenario("paper").net_file)
    radius, v, dt = road.ring_radius, 8.0, 0.1
    omega = v / radius
    lines, with_cols = [], []
    chord = 2 * radius * math.sin(omega * dt / 2) / dt
    for i in range(40):
        a = omega * i * dt
        x, y = road.centre + radius * np.array([math.cos(a), math.sin(a)])
        h = math.atan2(math.sin(a + math.pi / 2), math.cos(a + math.pi / 2))
        lines.append(f"1,{i * dt:.1f},{x:.6f},{y:.6f},{h:.9f}\n")
        with_cols.append(f"1,{i * dt:.1f},{x:.6f},{y:.6f},{h:.9f},{chord:.9f},{omega:.9f}\n")
    bare, full = tmp_path / "bare.csv", tmp_path / "full.csv"
    bare.write_text("track_id,time,x,y,heading\n" + "".join(lines))
    full.write_text("track_id,time,x,y,heading,speed,yaw_rate\n" + "".join(with_cols))
    out = {}
    for f in (bare, full):
        res = run("forecast", str(f), "--map", str(get_scenario("paper").net_file), "--no-filter",
                  "--every", "0.5", "--model", "ctrv",
                  "--out", str(tmp_path / f"fc-{f.stem}.csv"))  # fmt: skip
        assert res.returncode == 0, res.stderr
        with open(tmp_path / f"fc-{f.stem}.csv", newline="") as handle:
            out[f.stem] = list(csv.DictReader(handle))
    late = [r for r in out["bare"] if float(r["t0"]) >= 0.5]
    assert len(late) > 100 and len(late) == sum(float(r["t0"]) >= 0.5 for r in out["full"])
    for a, b in zip(late, [r for r in out["full"] if float(r["t0"]) >= 0.5], strict=True):
        assert a["hypothesis"] == b["hypothesis"] and a["time"] == b["time"]
        assert abs(float(a["x"]) - float(b["x"])) < 1e-3
        assert abs(float(a["y"]) - float(b["y"])) < 1e-3


def test_demo_mp4_without_ffmpeg_fails_before_any_work(tmp_path: Path) -> None:
    import os

    pic = tmp_path / "demo.png"
    empty = tmp_path / "bin"
    empty.mkdir()
    res = subprocess.run(
        [sys.executable, "-m", "agents.cli", "demo", "--seconds", "5", "--out", str(pic),
         "--episode", str(tmp_path / "e.mp4")],
        capture_output=True, text=True, check=False, env={**os.environ, "PATH": str(empty)},
    )  # fmt: skip
    _one_error_line(res, "e.mp4", "ffmpeg", ".gif", "directory")
    assert res.stdout == "" and not pic.exists()
    res = run("demo", "--seconds", "5", "--out", str(pic), "--episode", str(tmp_path / "e.png"))
    _one_error_line(res, "e.png", "unknown episode format")
    assert not pic.exists()


@pytest.mark.parametrize(
    "command", ["estimate", "estimate --smooth", "segment", "segment --causal", "forecast"]
)
def test_a_gap_before_a_track_could_start_is_one_line(tmp_path: Path, command: str) -> None:
    """Track 1 misses t = 0.3 s: its first three rows can never be estimated (the tracker
    starts a track from 8 consecutive rows), so the commands say so instead of failing late."""
    times = [0.0, 0.1, 0.2, *np.round(np.arange(0.4, 2.0, 0.1), 1)]
    bad = tmp_path / "gap.csv"
    bad.write_text("track_id,time,x,y,heading\n"
                   + "".join(f"1,{t:.1f},{8 * t:.2f},0,0\n" for t in times))  # fmt: skip
    out = tmp_path / "out.csv"
    name, *flags = command.split()
    net = ["--map", str(get_scenario("paper").net_file)] if name != "estimate" else []
    res = run(name, str(bad), "--out", str(out), *net, *flags)
    _one_error_line(res, "gap.csv", "track '1' has a gap", "t=0 s")
    assert not out.exists()


def test_an_unknown_option_is_named_with_its_command(tmp_path: Path) -> None:
    res = run("estimate", str(tmp_path / "x.csv"), "--out", str(tmp_path / "y.csv"), "--frobnicate")
    _one_error_line(res, "roundabout estimate: error:", "--frobnicate")


def test_map_lists_each_arm_with_its_number_and_kind(tmp_path: Path) -> None:
    """The paper net's arms are west, south, east, north (0-3); a generated net with a
    north entry only and a south exit only says which arm is which."""
    from roundabout_env.scenarios.build import RoundaboutSpec, build_net

    res = run("map", str(get_scenario("paper").net_file))
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[1:] == [
        "  arm 0 at -180.0 deg: entry and exit",
        "  arm 1 at -90.0 deg: entry and exit",
        "  arm 2 at 0.0 deg: entry and exit",
        "  arm 3 at 90.0 deg: entry and exit",
    ]
    spec = RoundaboutSpec("one-way", "test", radius=25.0, arm_angles=(0.0, 90.0, 180.0, 270.0),
                          arm_kinds=("both", "entry", "both", "exit"),
                          approach_length=40.0)  # fmt: skip
    res = run("map", str(build_net(spec, tmp_path)))
    assert res.returncode == 0, res.stderr
    assert [line.split(": ")[-1] for line in res.stdout.splitlines()[1:]] == [
        "entry and exit", "exit only", "entry and exit", "entry only"]  # fmt: skip


def test_no_map_aid_reaches_the_filter(tmp_path: Path) -> None:
    """``forecast --no-map-aid`` writes the library's ``map_aid=False`` forecasts (the
    plain filter's, see tests/test_stack.py), which differ from the map-aided default."""
    from predictor.forecast import forecast_table

    net = str(get_scenario("paper").net_file)
    truth, noisy = tmp_path / "t.csv", tmp_path / "n.csv"
    assert run("record", "--scenario", "paper", "--seconds", "20", "--seed", "2",
               "--out", str(truth)).returncode == 0  # fmt: skip
    assert run("noisify", str(truth), "--seed", "2", "--out", str(noisy)).returncode == 0
    outs = {}
    for name, args in (("off", ["--no-map-aid"]), ("on", [])):
        res = run("forecast", str(noisy), "--map", net, "--out", str(tmp_path / f"{name}.csv"),
                  *args)  # fmt: skip
        assert res.returncode == 0, res.stderr
        outs[name] = (tmp_path / f"{name}.csv").read_text().splitlines()[1:]
    plain = forecast_table(read_tracks(noisy), load_map(net), map_aid=False).csv_lines()
    assert outs["off"] == plain and len(plain) > 100
    assert outs["on"] != outs["off"]


def test_segment_causal_no_map_aid_reaches_the_filter(tmp_path: Path) -> None:
    """``segment --causal --no-map-aid`` writes segment_tracks(map_aid=False)'s table."""
    from predictor.segmentation import segment_tracks

    from .test_stack import _noisy_paper

    _, noisy = _noisy_paper()
    src = tmp_path / "n.csv"
    write_tracks(noisy, src)
    net = str(get_scenario("paper").net_file)
    outs = {}
    for name, args in (("off", ["--no-map-aid"]), ("on", [])):
        res = run(
            "segment",
            str(src),
            "--map",
            net,
            "--causal",
            "--online",
            "--out",
            str(tmp_path / f"{name}.csv"),
            *args,
        )
        assert res.returncode == 0, res.stderr
        outs[name] = (tmp_path / f"{name}.csv").read_text()
    want = segment_tracks(
        read_tracks(src), load_map(net), source="causal", online=True, map_aid=False
    )
    write_tracks(want, tmp_path / "want.csv")
    assert outs["off"] == (tmp_path / "want.csv").read_text()
    assert outs["on"] != outs["off"]


@pytest.fixture(scope="module")
def with_indicators(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ind") / "tracks.csv"
    res = run("record", "--scenario", "paper", "--seconds", "60", "--seed", "1", "--indicator",
              "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
    return out


def _column(path: Path, name: str) -> list[str]:
    with path.open(newline="") as f:
        return [row[name] for row in csv.DictReader(f)]


def test_record_indicator_adds_sumos_turn_signals_as_the_last_column(
    with_indicators: Path,
) -> None:
    header = with_indicators.read_text().splitlines()[0]
    assert header == "track_id,time,x,y,heading,speed,yaw_rate,lane_id,policy,indicator"
    values = _column(with_indicators, "indicator")
    assert set(values) == {"none", "right"}  # SUMO signals right turns on a roundabout


def test_noisify_copies_indicators_unless_a_sensing_option_is_given(
    with_indicators: Path, tmp_path: Path
) -> None:
    copied, dark, perfect = tmp_path / "c.csv", tmp_path / "d.csv", tmp_path / "p.csv"
    res = run("noisify", str(with_indicators), "--seed", "2", "--out", str(copied))
    assert res.returncode == 0, res.stderr
    assert "indicators sensed" not in res.stdout
    truth = _column(with_indicators, "indicator")
    assert _column(copied, "indicator") == truth
    # nobody signals: all dark; the positions are those of the run without sensing
    res = run("noisify", str(with_indicators), "--seed", "2", "--indicator-compliance", "0",
              "--out", str(dark))  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "indicators sensed (compliance 0, miss 0.2, false 0.02)" in res.stdout
    assert set(_column(dark, "indicator")) <= {"none", "right", "left"}
    assert _column(dark, "x") == _column(copied, "x")
    lit = [v != "none" for v in _column(dark, "indicator")]
    assert 0 < sum(lit) < 0.04 * len(lit)  # only false detections, about 2%
    # everybody signals, a perfect sensor: the truth
    res = run("noisify", str(with_indicators), "--seed", "2", "--indicator-compliance", "1",
              "--indicator-miss", "0", "--indicator-false", "0", "--out", str(perfect))  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert _column(perfect, "indicator") == truth


def test_noisify_indicator_options_are_checked_in_one_line(
    recorded: Path, with_indicators: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out.csv"
    bad = [("--indicator-miss", "1.5"), ("--indicator-false", "-0.1"),
           ("--indicator-compliance", "nan"), ("--indicator-miss", "often")]  # fmt: skip
    for option, value in bad:
        res = run("noisify", str(with_indicators), "--seed", "1", option, value, "--out", str(out))
        _one_error_line(res, option)
    # a file without the column (a plain record) cannot be sensed: said with its name
    res = run("noisify", str(recorded), "--seed", "1", "--indicator-miss", "0.1", "--out", str(out))
    _one_error_line(res, recorded.name, "no indicator column", "record --indicator")
    assert not out.exists()


def test_noisify_help_states_the_indicator_models_defaults() -> None:
    from agents.cli import build_parser
    from predictor.indicators import IndicatorModel

    helps = {a.dest: a.help for a in build_parser().commands["noisify"]._actions}
    d = IndicatorModel()
    assert f"default {d.compliance:g}" in str(helps["indicator_compliance"])
    assert f"default {d.miss_rate:g}" in str(helps["indicator_miss"])
    assert f"default {d.false_rate:g}" in str(helps["indicator_false"])
