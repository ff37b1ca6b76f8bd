"""Timings of the bindings (a benchmark, not a test).

Usage: .venv/bin/python python/benchmarks/bench_kinematics.py
Prints the per-call cost of a single-pose ik (the binding's overhead over
the Rust call), vectorised ik / inverse_jacobian on 1e6 poses, vectorised
forward kinematics on the paper's trajectory, one HybridController.step
from Python, and the 5 s paper scenario from Python (compare with
`cargo bench -- scenario` for the same run from Rust).
"""

from __future__ import annotations

import timeit

import numpy as np
import pmech


def best(stmt, number: int, repeat: int = 5) -> float:
    """Best time per call (s) over `repeat` runs of `number` calls."""
    return min(timeit.repeat(stmt, number=number, repeat=repeat)) / number


def main() -> None:
    params = pmech.Params.paper()
    x = np.array([0.7, 0.3, -0.2])
    rng = np.random.default_rng(0)
    n = 1_000_000
    poses = np.column_stack([rng.uniform(0.64, 0.76, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)])
    t = np.linspace(0.0, 5.0, 5001)  # eq 44 at 1 ms
    trajectory = np.column_stack([0.7 + 0.02 * np.sin(2 * t), np.pi / 6 * np.sin(2 * t), np.pi / 6 * np.cos(2 * t)])
    lengths = pmech.ik(params, trajectory)
    controller = pmech.HybridController(pmech.HybridConfig.proposed(params))
    r = pmech.paper_trajectory(0.0)
    d, rates = pmech.ik(params, r.position), pmech.inverse_jacobian(params, r.position) @ r.velocity

    def step() -> None:
        controller.step(d, rates, 40.0, r.position, r.velocity, r.acceleration)

    rows = [
        ("ik, one pose", best(lambda: pmech.ik(params, x), 100_000), "us/call"),
        ("inverse_kinematics, one pose", best(lambda: pmech.inverse_kinematics(params, x), 20_000), "us/call"),
        ("ik, 1e6 poses", best(lambda: pmech.ik(params, poses), 1, 3), "s"),
        ("inverse_jacobian, 1e6 poses", best(lambda: pmech.inverse_jacobian(params, poses), 1, 3), "s"),
        (
            "forward_kinematics, 5001 rows (warm)",
            best(lambda: pmech.forward_kinematics(params, lengths, trajectory[0]), 1, 3),
            "s",
        ),
        ("HybridController.step (proposed)", best(step, 20_000), "us/call"),
        ("simulate_paper, 5 s (bpnn, ideal)", best(pmech.simulate_paper, 1, 5), "s"),
    ]
    for name, seconds, unit in rows:
        value = seconds * 1e6 if unit == "us/call" else seconds
        print(f"{name:40s} {value:10.4g} {unit}")


if __name__ == "__main__":
    main()
