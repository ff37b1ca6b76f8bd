"""pmech.plan_path (pm_sim::path) against the ``pm-sim path`` command: the
durations, the smoothing and the limited stretches of its --metrics-json,
stage (a)'s grid of its --profile-csv and the motion's samples of its --csv
(each read back from the CLI's own files), with default and with changed
options; refusals with their exact message (the CLI's too); bad arguments;
the GIL released while planning; the docs' example."""

from __future__ import annotations

import csv
import inspect
import json
import math
import re
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pmech
import pytest

import needs
from params_file import paper_params

ROOT = Path(__file__).resolve().parents[2]
FLANK_WALL = ROOT / "examples" / "paths" / "flank_wall.cl"
SAMPLES = ["t", "s", "speed", "acceleration", "jerk", "feed"]
GRID = ["grid_s", "speed_max", "feed_max", "feed_programmed", "limit", "limit_name"]


def pm_sim(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Runs the release build of the pm-sim command (cargo builds it if needed)."""
    needs.cargo_and_pm_sim()
    return subprocess.run(
        ["cargo", "run", "--release", "--quiet", "-p", "pm-sim", "--", "path", *args],
        cwd=ROOT,
        check=check,
        capture_output=True,
        text=True,
    )


def read_csv(path: Path) -> dict[str, list[str]]:
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert rows, path
    return {k: [r[k] for r in rows] for k in rows[0]}


def floats(column: list[str]) -> np.ndarray:
    return np.array([float(v) for v in column])


def check_profile(plan: dict, profile: dict[str, list[str]]) -> None:
    """The binding's grid against the CLI's --profile-csv (write_profile_csv)."""
    np.testing.assert_allclose(plan["grid_s"], floats(profile["s"]), rtol=1e-13, atol=0)
    np.testing.assert_allclose(plan["feed_max"], floats(profile["feed_max"]), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(plan["feed_programmed"], floats(profile["feed_programmed"]), rtol=1e-13, atol=0)
    assert plan["limit"].tolist() == profile["limit"]
    # The CSV's feed is the motion's ṡ at the last sample with s ≤ the grid
    # point's, times |t'| there (= feed_max / speed_max where that is > 0).
    k = np.clip(np.searchsorted(plan["s"], plan["grid_s"], side="right") - 1, 0, None)
    moving = plan["speed_max"] > 0
    tangent = plan["feed_max"][moving] / plan["speed_max"][moving]
    np.testing.assert_allclose(
        plan["speed"][k][moving] * tangent, floats(profile["feed"])[moving], rtol=1e-10, atol=1e-15
    )


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory) -> dict:
    """``pm-sim path flank_wall.cl`` with its three outputs (the ideal plant)."""
    out = tmp_path_factory.mktemp("flank_wall")
    m, p, c = out / "metrics.json", out / "profile.csv", out / "samples.csv"
    pm_sim(str(FLANK_WALL), "--metrics-json", str(m), "--profile-csv", str(p), "--csv", str(c))
    return {
        "metrics": json.loads(m.read_text(encoding="utf-8"))["path"],
        "profile": read_csv(p),
        "samples": read_csv(c),
    }


@pytest.fixture(scope="module")
def flank_wall() -> dict:
    return pmech.plan_path(FLANK_WALL)


def test_result_layout(flank_wall):
    r = flank_wall
    n, k = r["grid"], len(r["t"])
    for key in SAMPLES:
        assert isinstance(r[key], np.ndarray) and r[key].dtype == np.float64 and r[key].shape == (k,), key
    for key in GRID:
        assert isinstance(r[key], np.ndarray) and r[key].shape == (n,), key
    assert r["limit"].dtype.kind == "U" and r["limit_name"].dtype.kind == "U"
    assert set(r["limit"]) <= {"none", "feed", "joint_speed", "tip_acceleration", "force"}
    # Rest to rest at the controller's period, monotone along the path.
    np.testing.assert_allclose(np.diff(r["t"]), 1e-3, rtol=1e-9)
    assert r["speed"][0] == 0 and r["speed"][-1] == 0 and np.all(np.diff(r["s"]) >= 0)
    assert r["s"][-1] == pytest.approx(r["length"], abs=1e-9)
    assert r["cycle_time"] == r["t"][-1] and r["cycle_time"] >= r["duration_optimal"]
    assert np.all(r["feed_max"] <= r["feed_programmed"] * (1 + 1e-9))


def test_matches_the_cli_report(flank_wall, cli_run):
    r, m = flank_wall, cli_run["metrics"]
    assert m["file"] == str(FLANK_WALL)
    assert r["grid"] == m["grid"]
    for key, cli in [
        ("duration_optimal", m["duration_optimal"]),
        ("cycle_time", m["cycle_time"]),
        ("length", m["length"]),
        ("deviation_tip", m["smoothing"]["tip"]),
        ("deviation_axis", m["smoothing"]["axis"]),
        ("half_width", m["smoothing"]["half_width"]),
        ("jerk_limit", m["tip_jerk"][1]),
    ]:
        assert r[key] == pytest.approx(cli, rel=1e-12, abs=0), key
    assert len(r["limited"]) == len(m["limited"])
    for ours, theirs in zip(r["limited"], m["limited"], strict=True):
        assert ours["limit"] == theirs["limit"] and ours["line"] == theirs["line"]
        assert ours["s_start"] == pytest.approx(theirs["s_start"], rel=1e-12, abs=1e-15)
        assert ours["s_end"] == pytest.approx(theirs["s_end"], rel=1e-12, abs=1e-15)


def test_matches_the_cli_profile(flank_wall, cli_run):
    check_profile(flank_wall, cli_run["profile"])


def test_matches_the_cli_samples(flank_wall, cli_run):
    """The run's reference s and feed at each controller sample of the motion
    are the binding's samples (the run goes on 0.1 s past the motion):
    exactly where floor(t / T_s) = k; where it rounds to k - 1, the run's
    Motion::state(t) advances sample k - 1 by its jerk instead (1e-10 m)."""
    r, c = flank_wall, cli_run["samples"]
    t = floats(c["t"])
    during = t <= r["cycle_time"] + 1e-9
    t, s, feed = t[during], floats(c["s"])[during], floats(c["feed"])[during]
    k = np.rint(t / 1e-3).astype(int)
    assert k[-1] == len(r["t"]) - 1
    np.testing.assert_allclose(r["t"][k], t, rtol=0, atol=1e-12)
    exact = np.floor(t / 1e-3) == k
    assert exact.mean() > 0.99
    np.testing.assert_allclose(r["s"][k][exact], s[exact], rtol=0, atol=1e-15)
    np.testing.assert_allclose(r["feed"][k][exact], feed[exact], rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(r["s"][k], s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r["feed"][k], feed, rtol=0, atol=1e-6)


def test_options_as_the_cli(tmp_path):
    """Every option in the CLI's units (µm, m/min) against its --profile-csv
    and its summary line."""
    p = tmp_path / "profile.csv"
    run = pm_sim(
        str(FLANK_WALL), "--plan-only", "--profile-csv", str(p), "--tolerance-um", "10", "--tip-jerk", "20",
        "--tip-acceleration", "0.05", "--joint-speed", "0.02", "--force-bound", "900", "--rapid-m-min", "6",
        "--grid", "600",
    )  # fmt: skip
    r = pmech.plan_path(
        str(FLANK_WALL), tolerance=10e-6, tip_jerk=20.0, tip_acceleration=0.05, joint_speed=0.02,
        force_bound=900.0, rapid_feed=0.1, grid=600,
    )  # fmt: skip
    assert r["grid"] == 600
    check_profile(r, read_csv(p))
    # The joint speed and the tip acceleration limit somewhere, the feed elsewhere.
    assert {"joint_speed", "tip_acceleration", "feed"} <= set(r["limit"])
    summary = re.search(r"([\d.]+) s time-optimal, ([\d.]+) s jerk-limited", run.stdout + run.stderr)
    assert summary, run.stdout + run.stderr
    assert f"{r['duration_optimal']:.3f}" == summary[1] and f"{r['cycle_time']:.3f}" == summary[2]
    assert r["duration_optimal"] > pmech.plan_path(FLANK_WALL, grid=600)["duration_optimal"] + 0.1


def test_defaults_are_the_cli_defaults():
    """plan_path's defaults (SI) are ``pm-sim path --help``'s (µm, m/min)."""
    help_text = pm_sim("--help").stdout
    cli = dict(re.findall(r"^\s+--([a-z-]+) <[A-Z_]+>\n(?:.*\n)*?\s+\[default: ([^\]]+)\]", help_text, re.M))
    scale = {"tolerance-um": ("tolerance", 1e-6), "rapid-m-min": ("rapid_feed", 1 / 60)}
    defaults = inspect.signature(pmech.plan_path).parameters
    for option in ["tolerance-um", "tip-jerk", "tip-acceleration", "joint-speed", "force-bound", "rapid-m-min"]:
        name, factor = scale.get(option, (option.replace("-", "_"), 1.0))
        assert defaults[name].default == pytest.approx(float(cli[option]) * factor, rel=1e-15), option
    assert defaults["grid"].default is None and defaults["params"].default is None
    assert defaults["sample_time"].default == 1e-3  # the controller's period (JerkSettings::default)


ZERO_TOOL_VECTOR = """PARTNO/ZERO
UNITS/MM
MULTAX/ON
FEDRAT/600,MMPM
GOTO/0,0,0,0,0,1
GOTO/1,0,0,$
0,0,0
GOTO/2,0,0,0,0,1
"""


def test_refusal_has_the_cli_message(tmp_path):
    program = tmp_path / "zero.cl"
    program.write_text(ZERO_TOOL_VECTOR, encoding="utf-8")
    with pytest.raises(pmech.PathError) as info:
        pmech.plan_path(program)
    e = info.value
    assert str(e) == f"{program}:6: zero tool vector"
    assert (e.file, e.line, e.reason) == (str(program), 6, "zero tool vector")
    assert isinstance(e, pmech.PmechError) and isinstance(e, ValueError) and e.row is None
    cli = pm_sim(str(program), "--plan-only", check=False)
    assert cli.returncode == 1 and cli.stderr.strip() == f"error: {e}"


def test_refusals_of_the_reader(tmp_path):
    csv_program = tmp_path / "bad.csv"
    csv_program.write_text("x,y,z,i,j,k,feed\n0,0,0,0,0,1,600\n1,0,nan,0,0,1,\n", encoding="utf-8")
    with pytest.raises(pmech.PathError, match=re.escape(f"{csv_program}:3: z is not finite")):
        pmech.plan_path(csv_program)
    missing = tmp_path / "missing.cl"
    with pytest.raises(pmech.PathError, match=re.escape(f"{missing}:0: ")) as info:
        pmech.plan_path(missing)
    assert info.value.line == 0


@pytest.mark.parametrize(
    ("option", "value", "cli", "why"),
    [
        ("tip_jerk", math.nan, ["--tip-jerk=NaN"], "the tip jerk limit must be finite and > 0"),
        ("tip_jerk", 0.0, ["--tip-jerk=0"], "the tip jerk limit must be finite and > 0"),
        ("joint_speed", -0.5, ["--joint-speed=-0.5"], "the joint speed limit must be finite and > 0"),
        ("tip_acceleration", math.inf, ["--tip-acceleration=inf"], "the tip acceleration limit must be finite and > 0"),
        ("force_bound", 0.0, ["--force-bound=0"], "the force bounds must be finite with min < max"),
        ("force_bound", math.nan, ["--force-bound=NaN"], "the force bounds must be finite with min < max"),
        ("tolerance", 0.0, ["--tolerance-um=0"], "the smoothing tolerance must be finite and > 0"),
        ("rapid_feed", -1.0, ["--rapid-m-min=-60"], "the rapid feed must be finite and > 0"),
        ("sample_time", math.nan, None, "the sample time must be finite and > 0"),
        ("grid", 2, ["--grid=2"], "the grid must have 3 to 200000 points, got 2"),
        ("grid", 10_000_000, ["--grid=10000000"], "the grid must have 3 to 200000 points, got 10000000"),
    ],
)  # fmt: skip
def test_bad_settings(option, value, cli, why):
    """A setting out of range is refused before planning, at line 0, as the CLI refuses it."""
    with pytest.raises(pmech.PathError) as info:
        pmech.plan_path(FLANK_WALL, **{option: value})
    assert str(info.value) == f"{FLANK_WALL}:0: malformed: {why}"
    if cli is not None:
        run = pm_sim(str(FLANK_WALL), "--plan-only", *cli, check=False)
        assert run.returncode == 1 and run.stderr.strip() == f"error: {info.value}"


PARAMS_WITH_FRICTION = paper_params(400.0, 120.0, [5.0 * i for i in range(1, 5)])


def test_params_file_friction_as_the_cli(tmp_path):
    """The params file's friction narrows the force bounds as ``--params`` does:
    ±130 N hold the head along the flank wall without it, not with it."""
    params = tmp_path / "friction.toml"
    params.write_text(PARAMS_WITH_FRICTION, encoding="utf-8")
    options = ["--plan-only", "--force-bound", "130", "--joint-speed", "0.05"]
    assert pmech.plan_path(FLANK_WALL, force_bound=130.0, joint_speed=0.05)["grid"] == 801
    with pytest.raises(pmech.PathError, match="the force bounds cannot hold the head at rest") as info:
        pmech.plan_path(FLANK_WALL, params=params, force_bound=130.0, joint_speed=0.05)
    cli = pm_sim(str(FLANK_WALL), *options, "--params", str(params), check=False)
    assert cli.returncode == 1 and cli.stderr.strip() == f"error: {info.value}"
    assert info.value.line > 0


def test_bad_arguments(tmp_path):
    with pytest.raises(OverflowError):
        pmech.plan_path(FLANK_WALL, grid=-1)
    with pytest.raises(TypeError):
        pmech.plan_path(FLANK_WALL, tip_jerk="fast")
    with pytest.raises(TypeError):
        pmech.plan_path(FLANK_WALL, 50.0)  # options are keyword-only
    with pytest.raises(OSError, match="missing.toml"):
        pmech.plan_path(FLANK_WALL, params=tmp_path / "missing.toml")


def test_releases_the_gil():
    """Another Python thread keeps running while a plan is computed."""
    gaps: list[float] = []
    done = threading.Event()

    def tick() -> None:
        last = time.perf_counter()
        while not done.is_set():
            now = time.perf_counter()
            gaps.append(now - last)
            last = now

    ticker = threading.Thread(target=tick)
    ticker.start()
    time.sleep(0.02)
    start = time.perf_counter()
    try:
        pmech.plan_path(FLANK_WALL, grid=20_000)
    finally:
        elapsed = time.perf_counter() - start
        done.set()
        ticker.join()
    assert elapsed > 0.1
    assert max(gaps) < 0.5 * elapsed


def test_the_docs_example_runs(monkeypatch):
    """The Python block of docs/paths.md runs as written (from the repository's root)."""
    docs = (ROOT / "docs" / "paths.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", docs, re.S)
    assert len(blocks) == 1
    monkeypatch.chdir(ROOT)
    scope: dict = {}
    exec(compile(blocks[0], "docs/paths.md", "exec"), scope)  # noqa: S102
    assert scope["plan"]["grid"] > 0 and scope["slowed"].size < scope["plan"]["grid"]
