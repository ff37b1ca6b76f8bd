"""python -m pmech.figures writes the paper's Figs 6-17 and the capability maps."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from pmech import figures


def test_figure_command_writes_every_figure(tmp_path: Path):
    # A small capability map in the CLI's CSV layout (independent of pm-sim).
    csv = tmp_path / "map.csv"
    rows = ["z,alpha,beta,sigma_min,condition,force_z_4,force_z_3,moment_x_4,moment_x_3"]
    for z in (0.69, 0.7, 0.71):
        for a in (-0.2, 0.0, 0.2):
            for b in (-0.2, 0.0, 0.2):
                rows.append(f"{z},{a},{b},0.25,8.0,{7000 - 1e3 * abs(a)},{3500 - 1e3 * abs(b)},700,650")
    csv.write_text("\n".join(rows) + "\n")
    out = tmp_path / "figs"
    result = subprocess.run(
        [sys.executable, "-m", "pmech.figures", "--out", str(out), "--duration", "1.2", "--capability", str(csv)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    written = sorted(p.name for p in out.glob("*.png"))
    assert len(written) == 13, written
    assert "capability.png" in written
    assert [n[:5] for n in written if n.startswith("fig")] == [f"fig{k:02d}" for k in range(6, 18)]
    for name in written:
        assert (out / name).stat().st_size > 5000, name


def test_figures_accept_recordings_or_simulations(tmp_path: Path):
    class Run:
        t = np.linspace(0.0, 1.0, 50)
        task = np.zeros((50, 3))
        task_d = np.ones((50, 3))
        lengths = np.full((50, 4), 0.7)
        lengths_d = np.full((50, 4), 0.7001)
        command = np.ones((50, 4))
        desired_forces = np.zeros((50, 4))

    written = figures.paper_figures(Run(), Run(), tmp_path)
    assert len(written) == 12 and all(p.exists() for p in written)


def test_convergence_figure_of_the_adaptive_law(tmp_path: Path):
    """--estimates draws the convergence of the base parameters from a recording of
    the adaptive law; the truth is the payload's (its start error is the payload's)."""
    import pmech

    truth = figures.payload_truth(1.5)
    paper = np.asarray(pmech.structured_parameters(pmech.Params.paper()))
    assert truth[0] == 1.5 * paper[0] and np.array_equal(truth[14:], paper[14:])
    root = Path(__file__).resolve().parents[2]
    run = tmp_path / "adaptive.mcap"
    subprocess.run(
        ["cargo", "run", "--release", "--quiet", "-p", "pm-sim", "--", "excite", "--controller", "adaptive"]
        + ["--payload", "1.5", "--duration", "0.5", "--out", str(run)],
        cwd=root,
        check=True,
        capture_output=True,
    )
    out = tmp_path / "figs"
    command = [sys.executable, "-m", "pmech.figures", "--out", str(out), "--estimates", str(run)]
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert (out / "adaptive_convergence.png").stat().st_size > 5000
    # A recording of another law has no estimates: refused, named.
    plain = tmp_path / "bpnn.mcap"
    subprocess.run(
        ["cargo", "run", "--release", "--quiet", "-p", "pm-sim", "--", "excite", "--duration", "0.2", "--out", str(plain)],
        cwd=root,
        check=True,
        capture_output=True,
    )
    refused = subprocess.run([*command[:-1], str(plain)], capture_output=True, text=True, check=False)
    assert refused.returncode != 0 and "no /estimates" in refused.stderr
