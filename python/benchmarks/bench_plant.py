"""PlantBatch against a Python loop of Plant.step (a benchmark, not a test).

Usage: .venv/bin/python python/benchmarks/bench_plant.py [N]
Steps N plants (default 64) one sample period, both ways, on both presets,
400 times, and prints the fastest and the median time of one step of all
N plants, the fastest per plant, and the speed-up. The batch runs on
rayon's threads (RAYON_NUM_THREADS, default one per core) with the GIL
released; the loop makes N Python calls. With RAYON_NUM_THREADS=1 the
per-plant difference is the cost of a Python call of Plant.step over the
Rust step.
"""

from __future__ import annotations

import os
import statistics
import sys
import timeit

import numpy as np
import pmech


def timed(stmt, repeat: int = 400) -> tuple[float, float]:
    """Fastest and median time of one call (s) over `repeat` calls, each timed
    alone (a longer timed run is preempted on a loaded machine; the fastest
    call is the one nothing else interrupted)."""
    times = timeit.repeat(stmt, number=1, repeat=repeat)
    return min(times), statistics.median(times)


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 64
    print(f"{n} plants, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    for preset in ("ideal", "realistic"):
        plants = [pmech.Plant(preset, seed=i) for i in range(n)]
        for p in plants:
            p.reset()
        holds = [p.drive_forces for p in plants]
        batch = pmech.PlantBatch(n, preset)
        batch.reset()
        forces = np.ascontiguousarray(batch.drive_forces)

        def loop() -> None:
            for p, f in zip(plants, holds):
                p.step(f)

        def batched() -> None:
            batch.step(forces)

        (loop_min, loop_med), (batch_min, batch_med) = timed(loop), timed(batched)
        print(
            f"{preset:10s} {n} x Plant.step {loop_min * 1e6:8.1f} us, median {loop_med * 1e6:8.1f}"
            f" | PlantBatch.step {batch_min * 1e6:8.1f} us, median {batch_med * 1e6:8.1f}"
            f" | per plant {loop_min / n * 1e6:5.2f} / {batch_min / n * 1e6:5.2f} us"
            f" | speed-up {loop_min / batch_min:4.1f}x, median {loop_med / batch_med:4.1f}x"
        )


if __name__ == "__main__":
    main()
