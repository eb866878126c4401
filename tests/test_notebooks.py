"""The notebooks in notebooks/ run top to bottom, each in a fresh Jupyter kernel (nbclient), and are
stored without outputs. Their asserts are checks of the constraints they prototype."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
CELL_TIMEOUT_S = 120
"""Longest one cell may run [s]; a cell past it fails the test (nbclient's ``CellTimeoutError``)."""


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_a_kernel(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    # A kernel of this interpreter (jupyter_client runs the "python" of the kernel spec as sys.executable),
    # started in notebooks/; a failing cell raises CellExecutionError with its source and traceback.
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        allow_errors=False,
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.execution_count for c in code), "every code cell ran"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_stored_without_outputs(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    dirty = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and (c.outputs or c.execution_count)]
    assert not dirty, f"cells {dirty} keep outputs: clear them before committing (nbstripout {path.name})"


def test_there_are_notebooks() -> None:
    assert NOTEBOOKS, "notebooks/ should hold the constraint prototypes"
