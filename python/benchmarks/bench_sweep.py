"""Sweep throughput in Python (a benchmark, not a test): runs per second of
the 5 s paper scenario (BP-network PID, ideal preset) in process on one
thread, on rayon over all cores, and on a dask.distributed LocalCluster of
one single-threaded worker process per core, with Dask's overhead per run
as a fraction of a run.

Usage: .venv/bin/python python/benchmarks/bench_sweep.py [--runs 32]

Overhead per run = (wall time on the cluster x workers − runs x one run's
time) / runs, i.e. what each run costs the cluster beyond its own
simulation (scheduling, serialisation, result transfer), divided by one
run's time.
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

    with LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            pmech.sweep({"base": {"duration": 0.5}, "grid": {"seed": list(range(cores))}}, client=client)  # warm up
            dask = timed(lambda: pmech.sweep(spec, client=client))
    run = one / a.runs
    print(f"{a.runs} runs of the 5 s paper scenario, {cores} cores")
    print(f"one thread:        {a.runs / one:6.2f} runs/s ({run * 1e3:.1f} ms per run)")
    print(f"rayon, {cores} threads: {a.runs / all_cores:6.2f} runs/s (parallel efficiency {one / all_cores / cores:.0%})")
    overhead = (dask * cores - one) / a.runs
    print(
        f"Dask, {cores} workers:  {a.runs / dask:6.2f} runs/s "
        f"(overhead per run {overhead * 1e3:.1f} ms = {overhead / run:.1%} of a run)"
    )


if __name__ == "__main__":
    main()
