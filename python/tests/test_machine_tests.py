"""The machine-tool tests (SPEC section 7) from Python: the tool tip against
its formula written out in numpy, the circle's geometry, the contour report
against its samples, the recording read back equal, the circularity plot."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pmech
import pytest
from pmech import figures
from test_simulation import pm_sim

TIP_ARRAYS = ["tip", "tip_d", "tip_error", "axis_error", "phase_d", "phase", "contour", "deviation"]


def tip_and_axis(x: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """SPEC 1 and 7: t = [0, -z tan a, z] + L [sin b, -sin a cos b, cos a cos b]."""
    z, a, b = x[:, 0], x[:, 1], x[:, 2]
    axis = np.column_stack([np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)])
    return np.column_stack([np.zeros_like(z), -z * np.tan(a), z]) + length * axis, axis


@pytest.fixture(scope="module")
def circle_cw() -> pmech.SimulationResult:
    return pmech.simulate_paper(preset="realistic", trajectory="circle", direction="cw")


def test_the_tool_tip_is_the_spec_formula(circle_cw):
    r = circle_cw
    tip, axis = tip_and_axis(r.task, 0.2)
    tip_d, axis_d = tip_and_axis(r.task_d, 0.2)
    np.testing.assert_allclose(r.tip, tip, atol=1e-14)
    np.testing.assert_allclose(r.tip_d, tip_d, atol=1e-14)
    np.testing.assert_allclose(r.tip_error, np.linalg.norm(tip - tip_d, axis=1), atol=1e-14)
    chord = np.linalg.norm(axis - axis_d, axis=1)
    np.testing.assert_allclose(r.axis_error, 2 * np.arcsin(chord / 2), atol=1e-13)
    # The reference tip runs on the circle of 20 mm about [0, 0, 0.9] in x = 0.
    np.testing.assert_allclose(r.tip_d[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.hypot(r.tip_d[:, 1], r.tip_d[:, 2] - 0.9), 0.02, atol=1e-14)


def test_the_contour_report_summarises_the_whole_revolution(circle_cw):
    r = circle_cw
    m = r.metrics
    c = m["contour"]
    assert (c["test"], c["direction"], c["revolutions"]) == ("circle", "cw", 1)
    period = 2 * math.pi * 0.02 / (2 / 60)
    assert c["window_start"] == 0.5 and c["window_end"] == pytest.approx(0.5 + period, abs=1e-12)
    inside = (r.t >= c["window_start"] - 1e-12) & (r.t < c["window_end"] - 1e-12)
    assert c["samples"] == inside.sum() == math.ceil(period / 1e-3)
    assert len(r.t) == math.ceil((0.5 + period) / 1e-3)
    rms = lambda v: float(np.sqrt(np.mean(v[inside] ** 2)))  # noqa: E731
    assert c["contour_rms"] == pytest.approx(rms(r.contour), rel=1e-12)
    assert c["tracking_rms"] == pytest.approx(rms(r.tip_error), rel=1e-12)
    assert c["contour_max"] == pytest.approx(r.contour[inside].max(), rel=1e-15)
    assert c["deviation_min"] == pytest.approx(r.deviation[inside].min(), rel=1e-15)
    # The contour error: the tip's distance to the circle (closed form), at most the tracking error.
    radial = np.hypot(r.tip[:, 1], r.tip[:, 2] - 0.9) - 0.02
    np.testing.assert_allclose(r.contour, np.hypot(r.tip[:, 0], radial), atol=1e-12)
    np.testing.assert_allclose(r.deviation, radial, atol=1e-12)
    assert np.all(r.contour <= r.tip_error + 1e-12)
    # The tool-tip metrics of the same run (over [1 s, T]).
    late = r.t >= 1.0 - 1e-12
    assert m["tcp_max_1_5"] == pytest.approx(r.tip_error[late].max(), rel=1e-15)
    assert m["tool_axis_rms_1_5"] == pytest.approx(float(np.sqrt(np.mean(r.axis_error[late] ** 2))), rel=1e-12)


def test_the_cone_keeps_its_tilt_and_height():
    r = pmech.simulate_paper(trajectory="cone", tilt=math.radians(10.0), direction="cw")
    _, axis_d = tip_and_axis(r.task_d, 0.2)
    np.testing.assert_allclose(np.degrees(np.arccos(axis_d[:, 2])), 10.0, atol=1e-9)
    np.testing.assert_allclose(r.tip_d[:, 2], 0.9, atol=1e-14)
    # The tip's ellipse [L sin(th) cos(phi), h tan(th) sin(phi)] at the feed after the ramp.
    a, b = 0.2 * math.sin(math.radians(10.0)), 0.9 * math.tan(math.radians(10.0))
    np.testing.assert_allclose((r.tip_d[:, 0] / a) ** 2 + (r.tip_d[:, 1] / b) ** 2, 1.0, atol=1e-12)
    speed = np.linalg.norm(np.diff(r.tip_d, axis=0), axis=1) / 1e-3
    np.testing.assert_allclose(speed[r.t[1:] > 0.51], 2 / 60, rtol=1e-4)
    c = r.metrics["contour"]
    assert (c["test"], c["direction"], c["revolutions"]) == ("cone", "cw", 1)


def test_the_paper_trajectory_has_tip_metrics_but_no_contour():
    r = pmech.simulate_paper(duration=1.2, entry="paper")
    assert r.phase is None and r.contour is None and r.deviation is None and r.phase_d is None
    assert r.tip.shape == (1200, 3) and r.tip_error.shape == (1200,)
    assert "contour" not in r.metrics and r.metrics["tool_length"] == 0.2
    assert r.metrics["tcp_rms_1_5"] > 0.0
    longer = pmech.simulate_paper(duration=1.2, tool_length=0.3, entry="paper")
    assert longer.metrics["tool_length"] == 0.3
    tip, _ = tip_and_axis(longer.task, 0.3)
    np.testing.assert_allclose(longer.tip, tip, atol=1e-14)


def test_bad_tests_are_refused():
    with pytest.raises(ValueError, match="^trajectory must be one of"):
        pmech.simulate_paper(trajectory="spiral")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="^direction must be one of"):
        pmech.simulate_paper(trajectory="circle", direction="up")  # type: ignore[arg-type]
    with pytest.raises(pmech.SimulationError, match="`radius` = 0 is outside"):
        pmech.simulate_paper(trajectory="circle", radius=0.0)
    with pytest.raises(pmech.SimulationError, match="out of reach"):
        pmech.simulate_paper(trajectory="cone", tilt=math.radians(60.0))
    with pytest.raises(pmech.SimulationError, match="needs the ramp and one revolution"):
        pmech.simulate_paper(trajectory="circle", duration=1.0)
    with pytest.raises(pmech.ParamsError):
        pmech.simulate_paper(tool_length=0.0)


def test_the_recording_reads_back_equal(tmp_path):
    path, polar, metrics = tmp_path / "circle.mcap", tmp_path / "polar.csv", tmp_path / "m.json"
    pm_sim(
        "paper", "--trajectory", "circle", "--direction", "cw", "--preset", "realistic",
        "--out", str(path), "--polar-csv", str(polar), "--metrics-json", str(metrics),
    )  # fmt: skip
    recording = pmech.read_mcap(path)
    run = pmech.simulate_paper(preset="realistic", trajectory="circle", direction="cw")
    for name in ["t", "task", "task_d", *TIP_ARRAYS]:
        np.testing.assert_allclose(getattr(recording, name), getattr(run, name), rtol=1e-12, atol=1e-15, err_msg=name)
    assert recording.metrics == run.metrics == json.loads(metrics.read_text(encoding="utf-8"))
    from_csv, from_mcap, from_run = figures.read_polar(polar), figures.read_polar(path), figures.polar_run(run)
    for p in (from_mcap, from_run):
        assert (p.test, p.direction) == (from_csv.test, from_csv.direction) == ("circle", "cw")
        np.testing.assert_allclose(p.deviation, from_csv.deviation, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(p.phase, from_csv.phase, rtol=1e-12, atol=1e-15)
    assert len(from_csv.phase) == run.metrics["contour"]["samples"]


def test_the_circularity_plot_overlays_runs(tmp_path: Path):
    phase = np.linspace(0.0, 2 * np.pi, 400, endpoint=False)
    rows = ["test,direction,t,phase_d,phase,contour,deviation,tracking"]
    for k, p in enumerate(phase):
        d = 2e-6 * np.cos(2 * p)
        rows.append(f"circle,ccw,{0.5 + k * 1e-3},{p},{p},{abs(d)},{d},{2 * abs(d)}")
    csv = tmp_path / "ccw.csv"
    csv.write_text("\n".join(rows) + "\n")
    run = figures.read_polar(csv)
    np.testing.assert_allclose(run.deviation, 2e-6 * np.cos(2 * phase), atol=1e-20)
    cw = figures.PolarRun("circle", "cw", phase, -run.deviation, run.contour)
    out = figures.circularity_figure([run, cw], tmp_path / "figs")
    assert out.name == "circularity.png" and out.stat().st_size > 5000
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-m", "pmech.figures", "--out", str(tmp_path / "cli"), "--polar", str(csv)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "cli" / "circularity.png").exists()
    with pytest.raises(ValueError, match="not a --polar-csv file"):
        bad = tmp_path / "bad.csv"
        bad.write_text("a,b\n1,2\n")
        figures.read_polar(bad)
