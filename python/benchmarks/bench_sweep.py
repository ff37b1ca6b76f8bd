"""Sweep throughput in Python (a benchmark, not a test): runs per second of
the 5 s paper scenario (BP-network PID, ideal preset) in process on one
thread, on rayon over all cores, and on a dask.distributed LocalCluster of
one single-threaded worker process per core, with Dask's overhead per run
as a fraction of a run.

Usage: .venv/bin/python python/benchmarks/bench_sweep.py [--runs 32]

Overhead per run = (wall time on a one-worker cluster − wall time on one
thread in process) / runs: what each run costs beyond its own simulation
(scheduling, serialisation, result transfer) on the same single core,
divided by one run's time. (The many-worker figure also depends on how
many cores are free.)
"""

from __future__ import annotations

import argparse
import os
import time

import pmech


def timed(f) -> float:
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=32)
    a = p.parse_args()
    cores = os.cpu_count() or 1
    spec = {"random": {"draws": a.runs, "axes": {"seed": {"integers": [0, 1_000_000]}}}}
    pmech.sweep({"base": {"duration": 0.5}}, threads=1)  # warm up
    one = timed(lambda: pmech.sweep(spec, threads=1))
    all_cores = timed(lambda: pmech.sweep(spec, threads=cores))
    from dask.distributed import Client, LocalCluster

    def on_cluster(workers: int) -> float:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with Client(cluster) as client:
                pmech.sweep({"base": {"duration": 0.5}, "grid": {"seed": list(range(workers))}}, client=client)
                return timed(lambda: pmech.sweep(spec, client=client))

    dask = on_cluster(cores)
    dask_one = on_cluster(1)
    run = one / a.runs
    print(f"{a.runs} runs of the 5 s paper scenario, {cores} cores")
    print(f"one thread:        {a.runs / one:6.2f} runs/s ({run * 1e3:.1f} ms per run)")
    print(f"rayon, {cores} threads: {a.runs / all_cores:6.2f} runs/s (parallel efficiency {one / all_cores / cores:.0%})")
    print(f"Dask, {cores} workers:  {a.runs / dask:6.2f} runs/s")
    overhead = (dask_one - one) / a.runs
    print(
        f"Dask, 1 worker:     {a.runs / dask_one:6.2f} runs/s "
        f"(overhead per run against one thread in process {overhead * 1e3:.1f} ms = {overhead / run:.1%} of a run)"
    )


if __name__ == "__main__":
    main()
