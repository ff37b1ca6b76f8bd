"""pmech.sweep: the same runs in process (one thread), on rayon and on a real
dask.distributed LocalCluster of two worker processes, bit for bit; the
rows against simulate_paper and against the ``pm-sim sweep`` CSV; a sweep
across the stability boundary; the map."""

from __future__ import annotations

import math

import pmech
import pytest

import needs
from test_simulation import pm_sim

pd = needs.module("pandas")

# 8 short runs: both controllers, the paper's gains (unstable, they leave the
# stroke within 0.19 s) and the defaults, two drawn sensor seeds on the
# realistic plant, and one run that cannot start (a negative drive lag).
SPEC = {
    "base": {"duration": 0.3, "preset": "realistic"},
    "grid": {"controller": ["bpnn", "pid"], "gains": ["default", "paper"]},
    "random": {"draws": 2, "seed": 5, "axes": {"seed": {"integers": [0, 1000]}}},
}


@pytest.fixture(scope="module")
def serial():
    return pmech.sweep(SPEC, threads=1)


def test_rows_are_the_runs_in_order(serial):
    assert list(serial.columns) == pmech._native.sweep_columns()
    assert list(serial["index"]) == list(range(8))
    assert serial["id"].is_unique
    assert set(serial["controller"]) == {"bpnn", "pid"}


def test_rayon_gives_the_same_rows_bit_for_bit(serial):
    pd.testing.assert_frame_equal(pmech.sweep(SPEC, threads=2), serial, check_exact=True)


def test_a_row_is_simulate_paper_of_its_parameters(serial):
    # An independent path to the same run: the simulate_paper binding.
    row = serial[(serial["gains"] == "default") & (serial["controller"] == "pid")].iloc[1]
    r = pmech.simulate_paper(controller="pid", preset="realistic", duration=0.3, seed=int(row["seed"]))
    m = r.metrics
    for i in range(4):
        assert row[f"joint_rms_0_5_{i + 1}"] == m["joint_rms_0_5"][i]
        assert row[f"peak_force_{i + 1}"] == m["peak_force"][i]
    assert row["stable"] == m["stable"] and row["status"] == "ok"


def test_a_sweep_across_the_stability_boundary_records_the_unstable_runs(serial):
    paper = serial[serial["gains"] == "paper"]
    assert len(paper) == 4 and (paper["status"] == "unstable").all()
    assert paper["reason"].str.contains("stopped at t = |joint error above 0.005 m").all()
    assert not paper["stable"].any()
    assert (serial[serial["gains"] == "default"]["status"] == "ok").all()
    # A run that cannot start is an error row, not an exception.
    bad = pmech.sweep({"base": {"duration": 0.1, "drive_lag": -1.0}})
    assert list(bad["status"]) == ["error"] and "drive.time_constant" in bad["reason"][0]
    assert pd.isna(bad["joint_rms_0_5_1"][0])


def test_dask_local_cluster_gives_the_same_rows_bit_for_bit(serial, tmp_path):
    distributed = needs.module("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            df = pmech.sweep(SPEC, client=client)
            pids = set(client.run(lambda: __import__("os").getpid()).values())
            # Resumable through the cluster too: the first half is in the
            # file, the cluster runs the rest and the rows are appended.
            out = tmp_path / "dask.csv"
            pmech.sweep(half_spec(), out=out, threads=1)
            resumed = pmech.sweep(SPEC, client=client, out=out)
    assert len(pids) == 2
    pd.testing.assert_frame_equal(df, serial, check_exact=True)
    same_rows(resumed, serial)
    assert len(pmech.sweep_read_csv(out)) == 8


def half_spec() -> dict:
    """The first controller of SPEC: 4 of its 8 runs, with the same ids."""
    return {**SPEC, "grid": {**SPEC["grid"], "controller": ["bpnn"]}}


def same_rows(df, serial) -> None:
    """Cell by cell, bit for bit, empty cells equal (a CSV read back holds
    NaN where the frame holds None)."""
    assert list(df.columns) == list(serial.columns)
    for c in serial.columns:
        for x, y in zip(serial[c].tolist(), df[c].tolist(), strict=True):
            if empty(x):
                assert empty(y), (c, x, y)
            else:
                assert x == y, (c, x, y)


def test_a_sweep_with_out_resumes_and_keeps_every_finished_run(serial, tmp_path):
    out = tmp_path / "runs.csv"
    first = pmech.sweep(half_spec(), out=out, threads=1)
    assert len(first) == 4 and set(first["controller"]) == {"bpnn"}
    # An interrupted write leaves a partial last line: it is cut on resume.
    with open(out, "a") as f:
        f.write("deadbeef,3,ok,,0.3")
    runs = pmech._native.sweep_expand(__import__("json").dumps(SPEC), format="json")
    summary = pmech._native.sweep_to_csv(runs, out, 2)
    assert summary["ran"] == 4, summary  # only the runs the file lacked
    size = out.stat().st_size
    resumed = pmech.sweep(SPEC, out=out)
    assert out.stat().st_size == size  # nothing left to run
    same_rows(resumed, serial)
    assert pmech.sweep_read_csv(out)["id"].is_unique
    # Not a sweep CSV: refused, the file untouched.
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(pmech.PmechError, match="header"):
        pmech.sweep(SPEC, out=other)
    assert other.read_text() == "a,b\n1,2\n"


def test_sweep_output_refuses_a_malformed_row(tmp_path):
    output = pmech._native.SweepOutput(tmp_path / "o.csv")
    row = dict.fromkeys(pmech._native.sweep_columns(), None)
    row["id"] = "x"
    row["reason"] = object()
    with pytest.raises(TypeError, match="reason"):
        output.append(row)
    del row["reason"]
    with pytest.raises(KeyError):
        output.append(row)
    assert not output.holds("x")


def empty(v: object) -> bool:
    return v is None or v == "" or (isinstance(v, float) and math.isnan(v))


def test_the_cli_csv_has_the_same_rows(serial, tmp_path):
    import json

    toml = tmp_path / "s.toml"
    toml.write_text(
        '[base]\nduration = 0.3\npreset = "realistic"\n'
        '[grid]\ncontroller = ["bpnn", "pid"]\ngains = ["default", "paper"]\n'
        "[random]\ndraws = 2\nseed = 5\n[random.axes]\nseed = { integers = [0, 1000] }\n"
    )
    assert pmech._native.sweep_expand(toml.read_text()) == pmech._native.sweep_expand(json.dumps(SPEC), format="json")
    out = tmp_path / "out.csv"
    pm_sim("sweep", str(toml), "--out", str(out), "--quiet")
    same_rows(pmech.sweep_read_csv(out), serial)


def test_bad_specs_raise():
    with pytest.raises(pmech.PmechError, match="bandwith"):
        pmech.sweep({"grid": {"bandwith": [10.0]}})
    with pytest.raises(pmech.PmechError, match="not a run"):
        pmech._native.sweep_run("{}")


def test_map_draws_the_stability_boundary(tmp_path):
    needs.module("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    df = pmech.sweep(
        {"base": {"duration": 0.3}, "grid": {"gains": ["default"], "payload": [1.0, 1.5], "kv": [0.5, 3.0, 6.0]}}
    )
    ax = pmech.plot_sweep_map(df, "kv", "payload", "peak_force")
    assert len(ax.collections) >= 2
    ax.figure.savefig(tmp_path / "m.png")
    with pytest.raises(ValueError, match="filter"):
        pmech.plot_sweep_map(pd.concat([df, df]), "kv", "payload")


# Runs that stop early and runs that complete, on the realistic plant over
# 3.5 s: the paper's gains leave the stroke at 0.47 s; a 2 t payload step at
# 1.5 s stops the run at 1.66 s, at 3.2 s at 3.40 s (joint_rms_3_5 then has
# values); at 9 s it never happens and the run completes.
MIXED = {
    "base": {"preset": "realistic", "duration": 3.5, "payload_step_mass": 2000.0},
    "grid": {"gains": ["default", "paper"], "payload_step_time": [1.5, 3.2, 9.0]},
}


def flat_metrics(value: object, name: str = "") -> dict[str, object]:
    """The ``--metrics-json`` file flattened by hand: arrays as ``name_1`` ..."""
    if isinstance(value, dict):
        return {k2: v2 for k, v in value.items() for k2, v2 in flat_metrics(v, k).items()}
    if isinstance(value, list):
        return {k2: v2 for i, v in enumerate(value) for k2, v2 in flat_metrics(v, f"{name}_{i + 1}").items()}
    return {name: value}


def test_every_cell_of_a_mixed_sweep_is_its_runs_metrics_json(tmp_path):
    import json

    df = pmech.sweep(MIXED, threads=2)
    assert list(df.columns) == pmech._native.sweep_columns() and len(df) == 6
    params = set(json.loads(pmech._native.sweep_expand(json.dumps(MIXED), format="json")[0])["params"])
    durations = []
    for _, row in df.iterrows():
        out = tmp_path / f"{row['id']}.json"
        pm_sim(
            "paper",
            "--preset",
            "realistic",
            "--duration",
            "3.5",
            "--gains",
            row["gains"],
            "--payload-step",
            str(float(row["payload_step_mass"])),
            "--payload-step-time",
            str(float(row["payload_step_time"])),
            "--metrics-json",
            str(out),
        )
        metrics = flat_metrics(json.loads(out.read_text()))
        assert len(metrics) >= 47
        for name, want in metrics.items():
            if want is None and name not in row.index:
                # A metric the run does not have: its per-limb cells empty.
                cells = [row[c] for c in row.index if c.rsplit("_", 1)[0] == name and c.rsplit("_", 1)[1].isdigit()]
                assert len(cells) == 4 and all(empty(c) for c in cells), (name, cells)
                continue
            got = row[f"metric_{name}" if name in params else name]
            if want is None:
                assert empty(got), (name, got)
            else:
                assert got == want, (row["id"], name, got, want)
        durations.append(metrics["duration"])
    durations.sort()
    assert durations[0] < 0.5, durations
    assert sum(1.0 <= d < 3.0 for d in durations) == 1, durations
    assert sum(3.0 <= d < 3.49 for d in durations) == 1, durations
    assert sum(d >= 3.49 for d in durations) == 1, durations
    # The CLI's CSV of the same spec: the same cells.
    toml = tmp_path / "mixed.toml"
    toml.write_text(
        '[base]\npreset = "realistic"\nduration = 3.5\npayload_step_mass = 2000.0\n'
        '[grid]\ngains = ["default", "paper"]\npayload_step_time = [1.5, 3.2, 9.0]\n'
    )
    csv = tmp_path / "mixed.csv"
    pm_sim("sweep", str(toml), "--out", str(csv), "--quiet")
    same_rows(pmech.sweep_read_csv(csv), df)
