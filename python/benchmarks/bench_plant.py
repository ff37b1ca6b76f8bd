"""PlantBatch against a Python loop of Plant.step (a benchmark, not a test).

Usage: .venv/bin/python python/benchmarks/bench_plant.py [N]
Steps N plants (default 64) one sample period, both ways, on both presets,
and prints the best time per step of all N plants and the speed-up. The
batch runs on rayon's threads (RAYON_NUM_THREADS, default one per core)
with the GIL released; the loop makes N Python calls.
"""

from __future__ import annotations

import os
import sys
import timeit

import numpy as np
import pmech


def best(stmt, number: int, repeat: int = 7) -> float:
    """Best time per call (s) over `repeat` runs of `number` calls."""
    return min(timeit.repeat(stmt, number=number, repeat=repeat)) / number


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

        t_loop = best(loop, 50)
        t_batch = best(batched, 50)
        print(
            f"{preset:10s} {n} x Plant.step {t_loop * 1e6:9.1f} us | PlantBatch.step {t_batch * 1e6:8.1f} us"
            f" | speed-up {t_loop / t_batch:5.1f}x"
        )


if __name__ == "__main__":
    main()
