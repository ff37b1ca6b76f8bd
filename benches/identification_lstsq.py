"""The stacked base regressor of `cargo bench --bench identification` (a
60 s, 1 kHz recording, every sample) solved by numpy.linalg.lstsq, against
that bench's faer QR solve (its criterion median).

Usage: cargo bench --bench identification -- faer_lstsq   (writes the matrix)
       .venv/bin/python benches/identification_lstsq.py [--repeats K] [--target-dir DIR]

Checks that numpy's solution satisfies the normal equations (relative
1e-8) and prints the numpy median, the faer median and the ratio numpy / faer.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--target-dir", default=os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target")))
    args = ap.parse_args()
    target = Path(args.target_dir)
    shape = json.loads((target / "identification_lstsq.json").read_text())
    rows, cols = shape["rows"], shape["cols"]
    data = np.fromfile(target / "identification_lstsq.bin", dtype="<f8")
    w = data[: rows * cols].reshape(rows, cols)
    b = data[rows * cols :]
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        x, *_ = np.linalg.lstsq(w, b, rcond=None)
        times.append(time.perf_counter() - start)
    numpy_s = statistics.median(times)
    r = b - w @ x
    assert np.linalg.norm(w.T @ r) <= 1e-8 * np.linalg.norm(w.T @ b), "lstsq is not a least-squares solution"
    est = target / "criterion" / "identification" / "faer_lstsq" / "new" / "estimates.json"
    print(f"matrix {rows} x {cols}; numpy.linalg.lstsq median {numpy_s * 1e3:.2f} ms over {args.repeats}")
    if est.is_file():
        faer_s = json.loads(est.read_text())["median"]["point_estimate"] * 1e-9
        print(f"faer QR solve (criterion median) {faer_s * 1e3:.2f} ms; ratio numpy / faer = {numpy_s / faer_s:.2f}")
    else:
        print(f"no criterion result at {est}: run `cargo bench --bench identification -- faer_lstsq` first")


if __name__ == "__main__":
    main()
