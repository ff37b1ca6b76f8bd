"""Inverse kinematics and J_0 over 10^6 poses: plain vectorised numpy (what a
notebook user would otherwise write) against pmech's vectorised calls.

Usage: .venv/bin/python benches/numpy_vs_bindings.py [--poses N] [--repeats K]
(also run by `cargo bench --bench numpy_vs_bindings`).

The numpy code is written from SPEC.md §1-§3, independently of pm-core:
    R = Rot(x, alpha) Rot(y, beta), p = [0, -z tan alpha, z],
    c_i = p + R a_i - b_i, d_i = |c_i|, s_i = c_i / d_i,
    J_0 row i = s_i^T J_vp + (R a_i x s_i)^T J_wp  (J_0 = J_q J_p, eq 3-4).
It checks the two agree to 1e-9, then prints the median time of each over
`repeats` runs and the ratio numpy / pmech.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def rotations(alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """(N, 3, 3) R = Rot(x, alpha) Rot(y, beta) (SPEC §1, written out)."""
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    r = np.empty(alpha.shape + (3, 3))
    r[:, 0, 0] = cb
    r[:, 0, 1] = 0.0
    r[:, 0, 2] = sb
    r[:, 1, 0] = sa * sb
    r[:, 1, 1] = ca
    r[:, 1, 2] = -sa * cb
    r[:, 2, 0] = -ca * sb
    r[:, 2, 1] = sa
    r[:, 2, 2] = ca * cb
    return r


def joint_squares(base_radius: float, platform_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """b_i, a_i (4, 3), limbs 1-4 (SPEC §2 table)."""
    unit = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])
    return unit * base_radius, unit * platform_radius


def numpy_ik_and_j0(x: np.ndarray, base_radius: float, platform_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Limb lengths (N, 4) and J_0 (N, 4, 3) of the (N, 3) poses x."""
    z, alpha, beta = x[:, 0], x[:, 1], x[:, 2]
    b, a = joint_squares(base_radius, platform_radius)
    r = rotations(alpha, beta)
    tan = np.tan(alpha)
    p = np.stack([np.zeros_like(z), -z * tan, z], axis=1)
    ra = np.matmul(r, a.T).transpose(0, 2, 1)  # R a_i, (N, 4, 3)
    chords = p[:, None, :] + ra - b[None, :, :]
    lengths = np.sqrt(np.sum(chords * chords, axis=2))
    s = chords / lengths[:, :, None]
    # J_vp, J_wp (eq 4), (N, 3, 3).
    ca = np.cos(alpha)
    jv = np.zeros((x.shape[0], 3, 3))
    jv[:, 1, 0] = -tan
    jv[:, 1, 1] = -z / (ca * ca)
    jv[:, 2, 0] = 1.0
    jw = np.zeros((x.shape[0], 3, 3))
    jw[:, 0, 1] = 1.0
    jw[:, 1, 2] = ca
    jw[:, 2, 2] = np.sin(alpha)
    # a_i x s_i, by components (np.cross is several times slower here).
    moment = np.stack(
        [
            ra[..., 1] * s[..., 2] - ra[..., 2] * s[..., 1],
            ra[..., 2] * s[..., 0] - ra[..., 0] * s[..., 2],
            ra[..., 0] * s[..., 1] - ra[..., 1] * s[..., 0],
        ],
        axis=-1,
    )
    j0 = np.matmul(s, jv) + np.matmul(moment, jw)
    return lengths, j0


def random_poses(n: int, seed: int = 0) -> np.ndarray:
    """Poses around the paper trajectory, inside the paper preset's stroke."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.64, 0.76, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)])


def median_seconds(f, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        f()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()

    import pmech

    params = pmech.Params.paper()
    rb, ra = params.base_radius, params.platform_radius
    x = random_poses(args.poses)

    lengths, j0 = numpy_ik_and_j0(x, rb, ra)
    assert np.max(np.abs(lengths - pmech.ik(params, x))) <= 1e-9, "ik disagrees"
    assert np.max(np.abs(j0 - pmech.inverse_jacobian(params, x))) <= 1e-9, "J_0 disagrees"

    rows = [
        ("numpy  ik + J_0", median_seconds(lambda: numpy_ik_and_j0(x, rb, ra), args.repeats)),
        (
            "pmech  ik + J_0",
            median_seconds(lambda: (pmech.ik(params, x), pmech.inverse_jacobian(params, x)), args.repeats),
        ),
        ("pmech  ik", median_seconds(lambda: pmech.ik(params, x), args.repeats)),
        ("pmech  inverse_jacobian", median_seconds(lambda: pmech.inverse_jacobian(params, x), args.repeats)),
    ]
    print(f"numpy vs bindings, {args.poses} poses, median of {args.repeats} runs (agreement <= 1e-9 checked)")
    for name, seconds in rows:
        print(f"  {name:26s} {seconds * 1e3:9.2f} ms  ({seconds / args.poses * 1e9:7.1f} ns/pose)")
    ratio = rows[0][1] / rows[2][1]
    print(f"  ratio numpy / pmech (ik + J_0): {ratio:.1f}x")


if __name__ == "__main__":
    main()
