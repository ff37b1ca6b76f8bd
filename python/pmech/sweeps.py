"""Sweeps and Monte Carlo over the paper scenario, as pandas DataFrames.

    df = pmech.sweep("examples/sweep_map.toml")          # in process, on rayon
    df = pmech.sweep(spec, client=Client(LocalCluster()))  # over a Dask cluster
    df = pmech.sweep(spec, client="tcp://scheduler:8786")
    df = pmech.sweep(spec, out="results.csv")             # resumable: keeps every finished run

    df = pmech.sweep_read_csv("results.csv")             # the CSV of `pm-sim sweep`

    python -m pmech.sweeps SPEC.toml|RESULTS.csv --out map.png --x bandwidth --y payload \\
        [--value joint_rms_1_5] [--facet controller] [--csv results.csv]

A spec is the TOML of ``pm-sim sweep`` (a path or its text) or the same
structure as a dict: ``base`` (one run's parameters), ``grid`` (axes: every
combination), ``random`` (``draws``, ``seed``, ``axes`` of ``uniform``,
``normal``, ``integers``, ``choice``). Every run is determined by its
parameters alone (pm_sim::sweep), so the same spec gives the same rows,
bit for bit, in process, on any number of threads or on any cluster. A
failed or unstable run is a row with ``status`` ``"error"`` or
``"unstable"`` and its ``reason``; the sweep always finishes.

Needs the ``sweep`` extra (``pandas``; ``dask[distributed]`` for a
cluster; ``matplotlib`` for the maps).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pmech import _native


def _runs(spec: str | Path | Mapping[str, Any]) -> list[str]:
    if isinstance(spec, Mapping):
        return _native.sweep_expand(json.dumps(spec), format="json")
    text = str(spec)
    if "\n" not in text and Path(text).is_file():
        text = Path(text).read_text()
    return _native.sweep_expand(text, format="toml")


def _run_one(run: str) -> dict[str, Any]:
    """One Dask task: the run in the extension, GIL released."""
    return _native.sweep_run(run)


def sweep(
    spec: str | Path | Mapping[str, Any],
    client: Any = None,
    threads: int | None = None,
    out: str | Path | None = None,
) -> Any:
    """Runs a sweep and returns a ``pandas.DataFrame``, one row per run in
    expansion order, columns ``pmech._native.sweep_columns()`` (``id``,
    ``index``, ``status``, ``reason``, the parameters, the flattened
    metrics).

    Args:
        spec: a TOML file, TOML text, or a dict of the same structure.
        client: None runs in process on rayon (``threads`` threads, None:
            all cores, GIL released); a ``dask.distributed.Client`` maps the
            runs over its cluster (one task per run); a scheduler address
            (str) connects a client to it for this call.
        threads: rayon threads for the in-process run.
        out: a CSV file (the format of ``pm-sim sweep --out``) that keeps
            every finished run: each row is appended and flushed as its run
            finishes, and a sweep started again with the same ``out`` runs
            only the runs the file does not hold (an interrupted sweep, or a
            spec that grew). The frame returned is then the file's rows of
            this spec.

    Raises:
        PmechError: a malformed spec, or an ``out`` that is not a sweep CSV
            of this version.
    """
    import pandas as pd  # type: ignore[import-untyped]

    runs = _runs(spec)
    if out is not None:
        _to_csv(runs, Path(out), client, threads)
        ids = [json.loads(r)["id"] for r in runs]
        df = read_csv(out).drop_duplicates("id").set_index("id").loc[ids].reset_index()
        return df[_native.sweep_columns()]
    if client is None:
        rows = _native.sweep_local(runs, threads)
    elif isinstance(client, str):
        from dask.distributed import Client

        with Client(client) as c:
            rows = c.gather(c.map(_run_one, runs, pure=True))
    else:
        rows = client.gather(client.map(_run_one, runs, pure=True))
    return pd.DataFrame.from_records(rows, columns=_native.sweep_columns())


def _to_csv(runs: list[str], out: Path, client: Any, threads: int | None) -> None:
    """Appends to ``out`` the rows of the runs it does not hold yet."""
    if client is None:
        _native.sweep_to_csv(runs, out, threads)
        return
    if isinstance(client, str):
        from dask.distributed import Client

        with Client(client) as c:
            _to_csv(runs, out, c, threads)
        return
    from dask.distributed import as_completed

    output = _native.SweepOutput(out)
    todo = [r for r in runs if not output.holds(json.loads(r)["id"])]
    unwritten = []
    for future in as_completed(client.map(_run_one, todo, pure=True)):
        row = future.result()
        try:
            output.append(row)
        except _native.PmechError as e:  # the sweep goes on; named below
            unwritten.append(f"run {row['id']}: {e}")
    if unwritten:
        raise _native.PmechError(
            f"{out}: {len(unwritten)} rows not written (the other runs were): " + "; ".join(unwritten)
        )


def read_csv(path: str | Path) -> Any:
    """The CSV of ``pm-sim sweep --out`` as the DataFrame ``sweep`` returns
    (rows in expansion order, floats bit for bit)."""
    import pandas as pd  # type: ignore[import-untyped]

    with warnings.catch_warnings():
        # Deprecated in pandas 3 but still what reads floats bit for bit.
        warnings.simplefilter("ignore")
        df = pd.read_csv(
            path, dtype={"id": str, "reason": str}, keep_default_na=False, na_values=[""], float_precision="round_trip"
        )
    df["reason"] = df["reason"].fillna("")
    return df.sort_values("index").reset_index(drop=True)


def _values(df: Any, value: str) -> Any:
    """``value``, or the worst limb / coordinate of ``value_1 .. value_N``."""
    if value in df.columns:
        return df[value].astype(float)
    parts = [c for c in df.columns if c.startswith(value + "_") and c[len(value) + 1 :].isdigit()]
    if not parts:
        raise ValueError(f"no column {value!r} nor {value}_1 ...")
    return df[parts].astype(float).max(axis=1)


def plot_sweep_map(df: Any, x: str, y: str, value: str = "joint_rms_1_5", ax: Any = None, log: bool = True) -> Any:
    """Heat map of ``value`` over the grid axes ``x`` and ``y`` of a sweep
    (one run per cell; filter the other axes first), the unstable and failed
    runs masked and crossed, and the stability boundary (the 0.5 level of
    the stable/unstable field) drawn in black. ``value`` may name a per-limb
    metric (``joint_rms_1_5``, ``peak_force``): its worst limb is shown.
    Returns the axes."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    if df.duplicated([x, y]).any():
        raise ValueError(f"more than one run per ({x}, {y}) cell: filter the other axes first")
    xs = np.sort(df[x].astype(float).unique())
    ys = np.sort(df[y].astype(float).unique())
    v = np.full((len(ys), len(xs)), np.nan)
    stable = np.zeros_like(v)
    values = _values(df, value)
    ix = np.searchsorted(xs, df[x].astype(float).to_numpy())
    iy = np.searchsorted(ys, df[y].astype(float).to_numpy())
    ok = (df["status"] == "ok").to_numpy()
    v[iy[ok], ix[ok]] = values.to_numpy()[ok]
    stable[iy, ix] = ok
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    positive = v[np.isfinite(v) & (v > 0)]
    norm = LogNorm(positive.min(), positive.max()) if log and positive.size else None
    mesh = ax.pcolormesh(xs, ys, np.ma.masked_invalid(v), shading="nearest", norm=norm, cmap="viridis")
    ax.figure.colorbar(mesh, ax=ax, label=value + (" (worst)" if value not in df.columns else ""))
    bad = ~ok
    ax.scatter(xs[ix[bad]], ys[iy[bad]], marker="x", color="tab:red", s=12, label="unstable / failed")
    if 0 < stable.sum() < stable.size and len(xs) > 1 and len(ys) > 1:
        ax.contour(xs, ys, stable, levels=[0.5], colors="k", linewidths=1.5)
    ax.set(xlabel=x, ylabel=y)
    return ax


def main(argv: list[str] | None = None) -> int:
    """``python -m pmech.sweeps``: run a sweep in process and draw its map."""
    p = argparse.ArgumentParser(prog="python -m pmech.sweeps", description=main.__doc__)
    p.add_argument("spec", help="sweep spec (TOML), or the CSV of a finished `pm-sim sweep`")
    p.add_argument("--out", type=Path, required=True, help="PNG file")
    p.add_argument("--x", required=True)
    p.add_argument("--y", required=True)
    p.add_argument("--value", default="joint_rms_1_5")
    p.add_argument("--facet", help="one panel per value of this axis")
    p.add_argument("--csv", type=Path, help="also write the rows here")
    p.add_argument("--threads", type=int)
    a = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df = read_csv(a.spec) if a.spec.endswith(".csv") else sweep(a.spec, threads=a.threads)
    if a.csv:
        df.to_csv(a.csv, index=False)
    groups = list(df.groupby(a.facet)) if a.facet else [("", df)]
    fig, axes = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 4.2), squeeze=False)
    for ax, (name, part) in zip(axes[0], groups, strict=True):
        plot_sweep_map(part, a.x, a.y, a.value, ax=ax)
        ax.set_title(f"{a.facet} = {name}" if a.facet else "")
    fig.tight_layout()
    fig.savefig(a.out, dpi=80)
    counts = df["status"].value_counts().to_dict()
    print(f"wrote {a.out} ({len(df)} runs: {counts})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
