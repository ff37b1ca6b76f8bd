"""Every notebook in python/examples runs top to bottom (nbclient, a real kernel)."""

from __future__ import annotations

from pathlib import Path

import nbclient
import nbformat
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))
# What each notebook prints when it worked.
EXPECTED_TEXT = {
    "live.ipynb": "rejected by the daemon: out-of-stroke",
    "plant.ipynb": "bit for bit with simulate_paper: True",
}
# Notebooks that start pm-daemon.
NEEDS_DAEMON = {"live.ipynb"}


def test_there_are_notebooks() -> None:
    assert NOTEBOOKS, f"no notebooks in {EXAMPLES}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path: Path, tmp_path: Path, request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    if path.name in NEEDS_DAEMON:
        # The kernel inherits the environment: pmech.live.find_daemon() takes this binary.
        monkeypatch.setenv("PMECH_DAEMON", str(request.getfixturevalue("daemon_exe")))
    notebook = nbformat.read(path, as_version=4)
    # "python3" is ipykernel's native kernel: this interpreter (the venv
    # with pmech installed).
    client = nbclient.NotebookClient(
        notebook,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
        extra_arguments=["--HistoryManager.enabled=False"],
    )
    client.execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    # The notebook computed and plotted something.
    assert any(o.output_type == "display_data" and "image/png" in o.get("data", {}) for o in outputs)
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert EXPECTED_TEXT.get(path.name, "largest difference from the Rust simulator") in text
