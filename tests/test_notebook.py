"""The example notebook runs top to bottom (with a short training budget), so it never rots."""

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

pytestmark = pytest.mark.integration

NOTEBOOK = Path(__file__).parent.parent / "docs" / "examples" / "quickstart.ipynb"


def test_the_example_notebook_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("SB3_DFP_NOTEBOOK_STEPS", "1500")
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(notebook, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.get("outputs", [])]
    assert not [output for output in outputs if output.output_type == "error"]
    printed = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    assert printed.count("green,") == 3
    # The two pictures are shown inline
    assert sum("image/png" in output.get("data", {}) for output in outputs) == 2
    assert (tmp_path / "policy_green.png").exists() and os.path.getsize(tmp_path / "predictions.png") > 10_000
