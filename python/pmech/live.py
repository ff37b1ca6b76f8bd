"""Watch and steer a running ``pm-daemon`` from Python (issue 13).

    >>> from pmech import live                                  # doctest: +SKIP
    >>> conn = live.connect("default")                          # doctest: +SKIP
    >>> conn.latest(1000)["lengths"].shape                      # doctest: +SKIP
    (1000, 4)
    >>> fig = live.plot(conn, seconds=5, hz=4)                  # doctest: +SKIP

``connect`` returns a ``pmech.Live`` (the native class, see its docstring):
a background Rust thread keeps the last ``capacity`` cycle, feedback and
command frames of the daemon's services ``pm/<prefix>/...`` in ring buffers
without ever holding the GIL or slowing the daemon; ``latest(n)`` gives
them as numpy arrays, ``frames()`` iterates over new ones, ``status()`` is
the daemon's status with its rejections decoded. Steering (one client per
prefix): ``send_reference`` / ``wait_reference``, ``set_parameters`` /
``wait_parameters``, ``enable``, ``clear_fault``, ``stop``; the daemon's
refusals raise ``ReferenceRejected``, ``ParameterRejected``,
``RequestRejected`` (all ``LiveError``, a ``PmechError``).

``plot`` draws a live figure (joint errors ``reference_lengths - lengths``,
commanded and measured forces, period jitter) that updates at ``hz`` for
``seconds`` in a notebook and returns the figure (headless: drawn once per
update, nothing displayed). ``find_daemon`` locates the ``pm-daemon``
binary for notebooks and tests.
"""

from __future__ import annotations

import io
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from pmech._native import (
    Live,
    LiveError,
    LiveFrames,
    ParameterRejected,
    ReferenceRejected,
    RequestRejected,
)

__all__ = [
    "Live",
    "LiveError",
    "LiveFrames",
    "ParameterRejected",
    "ReferenceRejected",
    "RequestRejected",
    "connect",
    "find_daemon",
    "plot",
]


def connect(prefix: str = "default", *, domain: str | None = None, capacity: int = 10000) -> Live:
    """Connects to the daemon serving ``pm/<prefix>/...`` in the iceoryx2 ``domain``
    (None: the default) and keeps the last ``capacity`` frames of each stream.

    Raises LiveError if the prefix or domain is invalid or the services cannot be opened.
    A daemon that is not (yet) running is no error: the frames arrive once it publishes."""
    return Live(prefix, domain=domain, capacity=capacity)


def find_daemon() -> Path:
    """The ``pm-daemon`` binary: ``$PMECH_DAEMON``, else ``pm-daemon`` on the PATH, else the
    newest ``release`` / ``debug`` build in ``$CARGO_TARGET_DIR`` or the checkout's ``target``.

    Raises FileNotFoundError (build it with ``cargo build --release -p pm-daemon``)."""
    explicit = os.environ.get("PMECH_DAEMON")
    if explicit:
        path = Path(explicit)
        if not path.is_file():
            raise FileNotFoundError(f"PMECH_DAEMON={explicit} is not a file")
        return path
    on_path = shutil.which("pm-daemon")
    if on_path:
        return Path(on_path)
    roots = []
    if os.environ.get("CARGO_TARGET_DIR"):
        roots.append(Path(os.environ["CARGO_TARGET_DIR"]))
    # An editable install / a checkout: python/pmech/live.py -> <repo>/target.
    roots.append(Path(__file__).resolve().parents[2] / "target")
    found = [r / p / "pm-daemon" for r in roots for p in ("release", "debug") if (r / p / "pm-daemon").is_file()]
    if not found:
        raise FileNotFoundError(
            "no pm-daemon binary: set PMECH_DAEMON or build it with `cargo build --release -p pm-daemon`"
        )
    return max(found, key=lambda p: p.stat().st_mtime)


def _draw(axes: Any, frames: dict[str, np.ndarray]) -> None:
    t = frames["t"]
    error_um = (frames["reference_lengths"] - frames["lengths"]) * 1e6
    ax_err, ax_force, ax_jitter = axes
    # A cycle without a command (commanded 0, zero forces) is a gap, not a drop to 0.
    command = np.where(frames["commanded"][:, None] == 1, frames["command_force"], np.nan)
    for ax in axes:
        ax.clear()
        ax.grid(True)
    for i in range(4):
        ax_err.plot(t, error_um[:, i], label=f"d{i + 1}")
        line = ax_force.plot(t, command[:, i], label=f"Γ{i + 1}")[0]
        ax_force.plot(t, frames["measured_force"][:, i], "--", color=line.get_color(), linewidth=0.8)
    ax_err.set(ylabel="d_d − d (µm)", title="joint errors")
    ax_err.legend(loc="upper left", ncol=4, fontsize="small")
    ax_force.set(ylabel="force (N)", title="commanded (solid) and measured (dashed) forces")
    ax_force.legend(loc="upper left", ncol=4, fontsize="small")
    ax_jitter.plot(t, frames["jitter_ns"] * 1e-3, linewidth=0.8)
    ax_jitter.set(xlabel="t (s)", ylabel="jitter (µs)", title="period jitter")


def _in_kernel() -> bool:
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and hasattr(shell, "kernel")


def plot(conn: Live, seconds: float = 5.0, hz: float = 4.0, window: float = 2.0) -> Any:
    """A live figure of ``conn``'s last ``window`` seconds of cycle frames, redrawn at
    ``hz`` for ``seconds`` (then it returns; ``seconds=0``: one drawing): the joint errors
    ``reference_lengths - lengths`` per limb (µm), the commanded and measured forces (N), the
    period jitter (µs). In a Jupyter kernel it is displayed and updated in place (one output);
    elsewhere it is only drawn. Returns the ``matplotlib.figure.Figure`` (assign it, or the
    notebook shows it a second time)."""
    if not (hz > 0 and np.isfinite(hz)):
        raise ValueError(f"hz must be positive, got {hz}")
    if not (seconds >= 0 and np.isfinite(seconds)):
        raise ValueError(f"seconds must be finite and >= 0, got {seconds}")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 7), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    kernel = _in_kernel()
    handle = None
    end = time.monotonic() + seconds
    while True:
        feedback = conn.latest(1, source="feedback")
        period_s = float(feedback["period_ns"][-1]) * 1e-9 if len(feedback["period_ns"]) else 1e-3
        frames = conn.latest(max(1, int(window / period_s)))
        _draw(axes, frames)
        if kernel:
            # A PNG of its own (whatever the notebook's matplotlib backend), shown once and
            # then replaced in place.
            from IPython.display import Image, display

            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=80)
            image = Image(data=buf.getvalue(), format="png")
            if handle is None:
                handle = display(image, display_id=True)
            else:
                handle.update(image)
        if time.monotonic() >= end:
            return fig
        time.sleep(min(1.0 / hz, max(0.0, end - time.monotonic())))
