"""The figure of docs/paths.md: feed against path length, the active constraint shaded.

Reads the profiles that `pm-sim path FILE --plan-only --profile-csv P` writes
(columns s, feed_max, feed_programmed, limit, feed: stage (a)'s maximal tip
speed, the programmed feed, the constraint active on the maximal curve, and
the jerk-limited motion's tip speed at the same s) and draws one panel each.

Usage: python examples/paths/figure.py OUT.png TITLE=PROFILE.csv [TITLE=PROFILE.csv ...]
"""

import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLOURS = {
    "feed": "#cfe3f7",
    "joint_speed": "#f7dcb4",
    "tip_acceleration": "#d6efd0",
    "force": "#f4c6c6",
    "none": "#ffffff",
}


def read(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    cols = {k: [float(r[k]) for r in rows] for k in ("s", "feed_max", "feed_programmed", "feed")}
    cols["limit"] = [r["limit"] for r in rows]
    return cols


def panel(ax, title, p):
    s = [v * 1e3 for v in p["s"]]
    to_m_min = 60.0
    start = 0
    for k in range(1, len(s) + 1):
        if k == len(s) or p["limit"][k] != p["limit"][start]:
            ax.axvspan(s[start], s[min(k, len(s) - 1)], color=COLOURS.get(p["limit"][start], "#eeeeee"), lw=0)
            start = k
    ax.plot(s, [v * to_m_min for v in p["feed_programmed"]], "k--", lw=1, label="programmed feed")
    ax.plot(s, [v * to_m_min for v in p["feed_max"]], color="#1f4e99", lw=1.2, label="stage (a): maximal curve")
    ax.plot(s, [v * to_m_min for v in p["feed"]], color="#b8322a", lw=1.2, label="stage (b): jerk-limited motion")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("path length s (mm)")
    ax.set_ylabel("tip feed (m/min)")
    ax.set_xlim(s[0], s[-1])
    ax.set_ylim(0, 1.15 * max(max(p["feed_programmed"]), max(p["feed_max"])) * to_m_min)


def main(out, specs):
    fig, axes = plt.subplots(len(specs), 1, figsize=(9, 3.2 * len(specs)), squeeze=False)
    for ax, spec in zip(axes[:, 0], specs):
        title, path = spec.split("=", 1)
        panel(ax, title, read(path))
    handles, labels = axes[0, 0].get_legend_handles_labels()
    handles += [plt.Rectangle((0, 0), 1, 1, color=c) for c in COLOURS.values()]
    labels += [f"active: {k}" for k in COLOURS]
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
