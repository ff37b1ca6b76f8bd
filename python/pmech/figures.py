"""The paper's Figs 6-17 (and the force-capability maps) as PNG files, or
the circularity plot of the machine-tool tests.

    python -m pmech.figures --out DIR [--duration 5] [--preset ideal]
                            [--mcap BPNN.mcap --mcap-pid PID.mcap]
                            [--capability MAP.csv]
    python -m pmech.figures --out DIR --polar CCW.csv --polar CW.mcap
    python -m pmech.figures --out DIR --estimates RUN.mcap [--estimates ...]
                            [--payload 1.5]

Figures 6-14 come from the proposed controller's run, Figs 15-17 compare
it with the conventional PID; the runs are simulated afresh
(``pmech.simulate_paper``, with the paper's start: ``entry="paper"``)
unless recordings are given (``pmech.read_mcap`` of ``pm-sim paper --out``;
``--entry paper`` for the paper's start). ``--capability`` draws the heat maps of
``pm-sim capability --out MAP.csv`` beside the conditioning of J_0.
``--polar`` draws only ``circularity.png``: the contour deviation of each
machine-tool test run given (``pm-sim paper --trajectory circle|cone``'s
``--polar-csv`` or ``--out`` recording) against the phase φ of the
reference path, magnified around the reference circle, the runs overlaid
(both directions of a circle, say). ``--estimates`` draws only
``adaptive_convergence.png``: for each recording of the adaptive law on the
ideal plant (``pm-sim excite --controller adaptive --payload P --out``),
the relative error of every identifiable base parameter whose truth is not
zero (the paper's model with the platform's mass and inertia × ``--payload``,
no friction) against time.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, out: Path, name: str) -> Path:
    path = out / name
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def paper_figures(proposed: Any, conventional: Any, out: Path) -> list[Path]:
    """Figs 6-17 from two runs (SimulationResult or Recording objects with
    ``t``, ``task``, ``task_d``, ``lengths``, ``lengths_d``, ``command``,
    ``desired_forces``). Returns the files written."""
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    t = np.asarray(proposed.t)
    error = np.asarray(proposed.lengths_d) - np.asarray(proposed.lengths)
    for i in range(4):
        fig, ax = plt.subplots(figsize=(6, 3.2))
        ax.plot(t, error[:, i] * 1e6)
        ax.set(xlabel="t (s)", ylabel=f"d{i + 1} error (µm)", title=f"Fig {6 + i}: position error of actuated joint {i + 1}")
        ax.grid(True)
        written.append(_save(fig, out, f"fig{6 + i:02d}_joint{i + 1}_error.png"))
    force_error = np.asarray(proposed.command) - np.asarray(proposed.desired_forces)
    for i in range(3):
        fig, ax = plt.subplots(figsize=(6, 3.2))
        ax.plot(t, force_error[:, i])
        ax.set(xlabel="t (s)", ylabel=f"Γ{i + 1} − τd{i + 1} (N)", title=f"Fig {10 + i}: driving-force error of joint {i + 1}")
        ax.grid(True)
        written.append(_save(fig, out, f"fig{10 + i:02d}_force{i + 1}_error.png"))
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for i in range(4):
        ax.plot(t, np.asarray(proposed.lengths_d)[:, i], label=f"d{i + 1}")
    ax.set(xlabel="t (s)", ylabel="desired length (m)", title="Fig 13: desired positions of the actuated joints")
    ax.legend()
    ax.grid(True)
    written.append(_save(fig, out, "fig13_desired_lengths.png"))
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for i in range(4):
        ax.plot(t, np.asarray(proposed.desired_forces)[:, i], label=f"τ{i + 1}")
    ax.set(xlabel="t (s)", ylabel="desired force (N)", title="Fig 14: desired driving forces")
    ax.legend()
    ax.grid(True)
    written.append(_save(fig, out, "fig14_desired_forces.png"))
    names = [("z", "m", 1.0), ("α", "rad", 1.0), ("β", "rad", 1.0)]
    tc = np.asarray(conventional.t)
    for k, (name, unit, scale) in enumerate(names):
        fig, ax = plt.subplots(figsize=(6, 3.2))
        ax.plot(t, np.asarray(proposed.task_d)[:, k] * scale, "k--", label="desired")
        ax.plot(t, np.asarray(proposed.task)[:, k] * scale, label="BP-NN PID")
        ax.plot(tc, np.asarray(conventional.task)[:, k] * scale, label="PID")
        ax.set(xlabel="t (s)", ylabel=f"{name} ({unit})", title=f"Fig {15 + k}: tracking comparison in {name}")
        ax.legend()
        ax.grid(True)
        written.append(_save(fig, out, f"fig{15 + k:02d}_{['z', 'alpha', 'beta'][k]}_comparison.png"))
    return written


def capability_figures(csv: Path, out: Path) -> list[Path]:
    """Heat maps over (α, β) at the middle z of ``pm-sim capability``'s CSV:
    the −z force and x-moment capability with and without limb 4, and
    σ_min(J_0). Returns the files written."""
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    data = np.genfromtxt(csv, delimiter=",", names=True)
    zs = np.unique(data["z"])
    z = zs[len(zs) // 2]
    rows = data[np.isclose(data["z"], z)]
    alphas, betas = np.unique(rows["alpha"]), np.unique(rows["beta"])

    def grid(column: str) -> np.ndarray:
        g = np.full((len(betas), len(alphas)), np.nan)
        for r in rows:
            g[np.searchsorted(betas, r["beta"]), np.searchsorted(alphas, r["alpha"])] = r[column]
        return g

    panels = [
        ("force_z_4", "−z force, 4 limbs (N)"),
        ("force_z_3", "−z force, limb 4 removed (N)"),
        ("moment_x_4", "x moment, 4 limbs (N·m)"),
        ("moment_x_3", "x moment, limb 4 removed (N·m)"),
        ("sigma_min", "σ_min(J_0)"),
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.6))
    extent = (alphas[0], alphas[-1], betas[0], betas[-1])
    for ax, (column, title) in zip(axes, panels):
        image = ax.imshow(grid(column), origin="lower", extent=extent, aspect="auto")
        ax.set(xlabel="α (rad)", ylabel="β (rad)", title=title)
        fig.colorbar(image, ax=ax)
    fig.suptitle(f"Force capability at z = {z:.3f} m (drive limit as in the CSV run)")
    return [_save(fig, out, "capability.png")]


@dataclass(frozen=True)
class PolarRun:
    """A machine-tool test's contour deviation over its whole revolutions
    after the ramp (SI units).

    Attributes:
        test: ``"circle"`` or ``"cone"``.
        direction: ``"ccw"`` or ``"cw"``.
        phase: phase φ of the reference path's point nearest the tip (rad), (N,).
        deviation: signed deviation along the path's outward normal (m), (N,).
        contour: contour error, the distance to the path (m), (N,).
    """

    test: str
    direction: str
    phase: NDArray[np.float64]
    deviation: NDArray[np.float64]
    contour: NDArray[np.float64]


def read_polar(path: str | os.PathLike[str]) -> PolarRun:
    """The polar data of ``pm-sim paper --trajectory ... --polar-csv FILE``
    (a ``.csv``) or of its ``--out`` recording (a ``.mcap``); for a
    ``SimulationResult`` see ``polar_run``.

    Raises:
        ValueError: the file is not a machine-tool test's (no contour data).
    """
    path = Path(path)
    if path.suffix == ".mcap":
        import pmech

        return polar_run(pmech.read_mcap(str(path)))
    data = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    data = np.atleast_1d(data)
    if data.dtype.names is None or not {"test", "direction", "phase", "deviation"} <= set(data.dtype.names):
        raise ValueError(f"{path}: not a --polar-csv file")
    return PolarRun(
        test=str(data["test"][0]),
        direction=str(data["direction"][0]),
        phase=np.asarray(data["phase"], dtype=np.float64),
        deviation=np.asarray(data["deviation"], dtype=np.float64),
        contour=np.asarray(data["contour"], dtype=np.float64),
    )


def polar_run(run: Any) -> PolarRun:
    """The polar data of a run (``SimulationResult`` or ``Recording`` of a
    machine-tool test): its samples inside ``metrics["contour"]``'s window.

    Raises:
        ValueError: the run has no contour data or report.
    """
    report = (run.metrics or {}).get("contour")
    if report is None or run.deviation is None:
        raise ValueError("not a machine-tool test's run (no contour report)")
    t = np.asarray(run.t)
    inside = (t >= report["window_start"] - 1e-12) & (t < report["window_end"] - 1e-12)
    return PolarRun(
        test=report["test"],
        direction=report["direction"],
        phase=np.asarray(run.phase)[inside],
        deviation=np.asarray(run.deviation)[inside],
        contour=np.asarray(run.contour)[inside],
    )


def circularity_figure(runs: list[PolarRun], out: Path, name: str = "circularity.png") -> Path:
    """The circularity plot: each run's deviation against φ, magnified
    around a reference circle, in the view of the first run's test (a
    circle seen from +x: φ = 0 up, increasing clockwise; a cone from +z:
    φ = 0 along +x, increasing counter-clockwise). Returns the file."""
    if not runs:
        raise ValueError("circularity_figure needs at least one run")
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    peak = max(float(np.nanmax(np.abs(r.deviation))) for r in runs)
    peak = peak if peak > 0 else 1e-9
    # The largest deviation drawn as a quarter of the reference radius.
    radius = 1.0
    gain = 0.25 * radius / peak
    fig = plt.figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(projection="polar")
    if runs[0].test == "circle":
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(-1)
    circle = np.linspace(0.0, 2 * np.pi, 721)
    ax.plot(circle, np.full_like(circle, radius), "k--", lw=0.8, label="reference")
    for r in runs:
        order = np.argsort(r.phase)
        ax.plot(
            r.phase[order],
            radius + gain * r.deviation[order],
            lw=1.0,
            label=f"{r.test} {r.direction}: max {np.nanmax(r.contour) * 1e6:.2f} µm",
        )
    ax.set_rticks([radius - 0.25, radius, radius + 0.25])
    ax.set_yticklabels([f"{-peak * 1e6:.2f} µm", "0", f"+{peak * 1e6:.2f} µm"])
    ax.set_rlim(0.0, radius + 0.35)
    ax.set_title(f"Contour deviation, magnified: the rings are 0 and ±{peak * 1e6:.2f} µm")
    ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.15), fontsize=8)
    return _save(fig, out, name)


def payload_truth(payload: float) -> NDArray[np.float64]:
    """theta (34,) of the paper's model with the platform's mass and inertia
    times ``payload``, no friction: the ideal plant of ``--payload``."""
    import pmech

    values = pmech.Params.paper().values()
    values["platform_mass"] *= payload
    values["platform_inertia"] = np.asarray(values["platform_inertia"]) * payload
    return np.asarray(pmech.structured_parameters(pmech.Params(**values)))


def convergence_figure(
    runs: list[tuple[str, NDArray[np.float64], NDArray[np.float64]]],
    truth: NDArray[np.float64],
    out: Path,
    name: str = "adaptive_convergence.png",
    every: int = 100,
) -> Path:
    """One panel per run ``(label, t (N,), estimates (N, 34))``: the relative
    error of each base parameter with a nonzero truth, every ``every``-th
    sample, on a log scale, with the 5 % line."""
    import pmech

    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    base = pmech.base_parameters()
    true_base = np.asarray(base.values(truth))
    shown = [i for i in range(len(true_base)) if abs(true_base[i]) > 1e-9]
    # "4.000000 upper.m" as "4 upper.m", "1.000000 x" as "x".
    names = [re.sub(r"([+-] )1 ", r"\1", re.sub(r"(\d+)\.0+\b", r"\1", n)) for n in base.names]
    fig, axes = plt.subplots(1, len(runs), figsize=(5.5 * len(runs), 5.2), sharey=True, squeeze=False)
    for ax, (label, t, estimates) in zip(axes[0], runs, strict=True):
        rows = range(0, len(t), every)
        values = np.array([base.values(estimates[k]) for k in rows])
        for i in shown:
            error = np.abs(values[:, i] - true_base[i]) / abs(true_base[i])
            ax.semilogy(t[list(rows)], np.maximum(error, 1e-6), label=names[i], lw=1.2)
        ax.axhline(0.05, color="k", ls="--", lw=0.8)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("t (s)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("|estimate - truth| / |truth|")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=2, frameon=False)
    fig.tight_layout(rect=(0, 0.2, 1, 1))
    path = out / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Command line (module docs)."""
    parser = argparse.ArgumentParser(prog="python -m pmech.figures", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="directory for the PNG files")
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time (s)")
    parser.add_argument("--preset", default="ideal", choices=["ideal", "realistic"], help="plant preset")
    parser.add_argument("--mcap", type=Path, help="recording of the proposed controller (pm-sim paper --out)")
    parser.add_argument("--mcap-pid", type=Path, help="recording of the conventional PID")
    parser.add_argument("--capability", type=Path, help="CSV of pm-sim capability: also draw its heat maps")
    parser.add_argument(
        "--polar",
        type=Path,
        action="append",
        help="a machine-tool test's --polar-csv or --out recording (repeatable): draw only the circularity plot",
    )
    parser.add_argument(
        "--estimates",
        type=Path,
        action="append",
        help="a recording of the adaptive law (pm-sim excite --controller adaptive --out; repeatable): "
        "draw only its convergence figure",
    )
    parser.add_argument("--payload", type=float, default=1.5, help="the plant's payload factor of --estimates runs")
    args = parser.parse_args(argv)
    if args.estimates:
        import pmech

        runs = []
        for path in args.estimates:
            recording = pmech.read_mcap(str(path))
            if recording.estimates is None:
                parser.error(f"{path}: no /estimates (not a run of the adaptive law)")
            runs.append((path.stem, recording.t, recording.estimates))
        print(convergence_figure(runs, payload_truth(args.payload), args.out))
        return 0
    if args.polar:
        print(circularity_figure([read_polar(p) for p in args.polar], args.out))
        return 0
    import pmech

    proposed: Any
    conventional: Any
    if args.mcap is not None:
        proposed = pmech.read_mcap(str(args.mcap))
    else:
        proposed = pmech.simulate_paper(controller="bpnn", preset=args.preset, duration=args.duration, entry="paper")
    if args.mcap_pid is not None:
        conventional = pmech.read_mcap(str(args.mcap_pid))
    else:
        conventional = pmech.simulate_paper(controller="pid", preset=args.preset, duration=args.duration, entry="paper")
    written = paper_figures(proposed, conventional, args.out)
    if args.capability is not None:
        written += capability_figures(args.capability, args.out)
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
