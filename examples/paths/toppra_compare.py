"""Stage (a) of pm_sim::path solved again by toppra (issue 35, bar "Optimal").

Reads the problem that crates/pm-sim/tests/path.rs writes (JSON: the grid,
the head's path X(s) with X' and X'', the limbs' speed coefficients
q' = J_0 X', the tip's |t'|, J_0, the controller model's mass matrix M and
task force at rest and along the path, the force bounds, the feed and the
joint speed limit) and solves the same discretised problem with toppra
0.6.10 (collocation, the same grid):

* the path handed to toppra has 8 channels: X (3), the four limb lengths'
  rates (their derivative is J_0 X'; their values are not used) and a tip
  channel whose derivative is |t'| and whose value is s;
* joint speeds and feed: one `JointVelocityConstraint` on the limb and tip
  channels (X unbounded);
* forces: a `SecondOrderConstraint` whose w is the task force
  F_X = M X'' s-dot² + h(X, X' s-dot) + M X' s-ddot + N (eq 23, the
  velocity term h quadratic in the path's velocity) and whose polyhedron
  F w <= g is the zonotope {J_0^T tau : tau in its box}, given by its
  facets, computed here from J_0 alone: for each pair of J_0's rows r_j,
  r_k the normal n = r_j x r_k and the support sum_i max(lo_i n.r_i,
  hi_i n.r_i) on either side (twelve half-spaces in R^3).

Prints JSON: toppra's duration (s) by the same trapezoid rule as
pm_sim::path::topp (t_{i+1} = t_i + 2 ds / (s-dot_i + s-dot_{i+1})) and its
`compute_parameterization` time (ms, best of 5, constraints' coefficients
included as toppra computes them there).

Usage: python examples/paths/toppra_compare.py problem.json
"""

import itertools
import json
import sys
import time

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint


def facets(j0, lo, hi):
    """F, g of the zonotope {J_0^T tau : lo <= tau <= hi} (module docs)."""
    rows, bounds = [], []
    for j, k in itertools.combinations(range(4), 2):
        n = np.cross(j0[j], j0[k])
        if np.linalg.norm(n) <= 1e-12 * np.linalg.norm(j0) ** 2:
            continue
        for normal in (n, -n):
            proj = j0 @ normal
            rows.append(normal)
            bounds.append(np.sum(np.maximum(lo * proj, hi * proj)))
    return np.array(rows), np.array(bounds)


class GridPath(toppra.interpolator.AbstractGeometricPath):
    """The 8-channel path at the grid points only (module docs)."""

    def __init__(self, s, q, dq, ddq):
        self.s, self.q, self.dq, self.ddq = s, q, dq, ddq

    def index(self, positions):
        k = np.clip(np.searchsorted(self.s, positions), 0, len(self.s) - 1)
        near = np.abs(self.s[k] - positions) <= 1e-12 * max(1.0, self.s[-1])
        if not np.all(near):
            raise ValueError("the path is known at its grid points only")
        return k

    def __call__(self, path_positions, order=0):
        table = (self.q, self.dq, self.ddq)[order]
        return table[self.index(np.asarray(path_positions))]

    @property
    def dof(self):
        return self.q.shape[1]

    @property
    def path_interval(self):
        return np.array([self.s[0], self.s[-1]])


def main(file):
    with open(file) as f:
        data = json.load(f)
    s = np.array(data["s"])
    task, task1, task2 = (np.array(data[k]) for k in ("task", "task_d1", "task_d2"))
    limbs1, tip1 = np.array(data["limbs_d1"]), np.array(data["tip_d1_norm"])
    j0s, mass = np.array(data["j0"]), np.array(data["mass"])
    rest, along = np.array(data["force_rest"]), np.array(data["force_along"])
    lo, hi = np.array(data["bounds_min"]), np.array(data["bounds_max"])
    n = len(s)
    zeros4 = np.zeros((n, 4))
    q = np.hstack([task, zeros4, s[:, None]])
    dq = np.hstack([task1, limbs1, tip1[:, None]])
    ddq = np.hstack([task2, zeros4, np.zeros((n, 1))])
    path = GridPath(s, q, dq, ddq)
    # h_i = the velocity term at X'_i: F_X(X', X'') − M X'' − N.
    velocity_term = along - rest - np.einsum("nij,nj->ni", mass, task2)

    def grid_index(qv):
        return int(path.index(np.array([qv[7]]))[0])

    def inv_dyn(qv, qdv, qddv):
        i = grid_index(qv)
        # h is quadratic in the path velocity: h(X, c X'_i) = c² h_i.
        scale = qdv[:3] @ task1[i] / max(task1[i] @ task1[i], 1e-300)
        return rest[i] + mass[i] @ qddv[:3] + scale * scale * velocity_term[i]

    table = [facets(j0s[i], lo, hi) for i in range(n)]

    def constraint_f(qv):
        return table[grid_index(qv)][0]

    def constraint_g(qv):
        return table[grid_index(qv)][1]

    big = 1e9
    vlim = np.array(
        [[-big, big]] * 3 + [[-data["joint_speed"], data["joint_speed"]]] * 4 + [[-data["feed"], data["feed"]]]
    )
    velocity = toppra.constraint.JointVelocityConstraint(vlim)
    force = toppra.constraint.SecondOrderConstraint(
        inv_dyn,
        constraint_f,
        constraint_g,
        dof=8,
        discretization_scheme=toppra.constraint.DiscretizationType.Collocation,
    )
    best, sd = float("inf"), None
    for _ in range(5):
        instance = toppra.algorithm.TOPPRA([velocity, force], path, gridpoints=s, solver_wrapper="seidel")
        start = time.perf_counter()
        _, sd, _ = instance.compute_parameterization(0.0, 0.0)
        best = min(best, time.perf_counter() - start)
    if sd is None:
        print(json.dumps({"duration": None, "time_ms": best * 1e3}))
        return
    v = sd[:-1] + sd[1:]
    duration = float(np.sum(np.where(v > 0, 2.0 * np.diff(s) / np.where(v > 0, v, 1.0), 0.0)))
    print(json.dumps({"duration": duration, "time_ms": best * 1e3, "x": (sd * sd).tolist()}))


if __name__ == "__main__":
    main(sys.argv[1])
