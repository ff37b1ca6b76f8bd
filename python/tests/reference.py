"""An independent numpy reference of SPEC §1-§2 and numeric helpers.

Written from SPEC.md, not from pm-core's code: the bindings' results are
compared against it, the SPEC §6 vectors and finite differences.
"""

from __future__ import annotations

import numpy as np

HOME = np.array([0.7, 0.0, 0.0])


def rotation(alpha: float, beta: float) -> np.ndarray:
    """R = Rot(x, alpha) Rot(y, beta), built from elementary rotations."""
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    rot_x = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    rot_y = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    return rot_x @ rot_y


def square(radius: float) -> np.ndarray:
    """Joint centres of limbs 1-4 (SPEC §2 table), one per row."""
    return np.array([[0.0, radius, 0.0], [radius, 0.0, 0.0], [0.0, -radius, 0.0], [-radius, 0.0, 0.0]])


def reference_position(x: np.ndarray) -> np.ndarray:
    """p = [0, -z tan alpha, z] (SPEC §1)."""
    z, alpha, _ = x
    return np.array([0.0, -z * np.tan(alpha), z])


def reference_chords(x: np.ndarray, base_radius: float = 0.2, platform_radius: float = 0.339) -> np.ndarray:
    """p + R a_i - b_i for the four limbs, one per row (SPEC §2)."""
    r = rotation(x[1], x[2])
    return reference_position(x) + square(platform_radius) @ r.T - square(base_radius)


def reference_lengths(x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(reference_chords(x), axis=1)


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    """Poses around the paper's trajectory (eq 44: |alpha|, |beta| <= pi/6)
    whose lengths lie inside the paper preset's stroke (0.487-1.034 m)."""
    return np.column_stack([rng.uniform(0.64, 0.76, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)])


def numeric_jacobian(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of f at x: column j = df/dx_j."""
    columns = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h
        columns.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(columns, axis=-1)
