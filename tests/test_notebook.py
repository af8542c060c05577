"""The example notebook runs top to bottom (with a short training budget), so it never rots."""

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

pytestmark = pytest.mark.integration

NOTEBOOK = Path(__file__).parent.parent / "docs" / "examples" / "quickstart.ipynb"


def check_outputs(notebook: nbformat.NotebookNode) -> None:
    """No error, the three goals' lines and the two pictures inline."""
    outputs = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.get("outputs", [])]
    assert not [output for output in outputs if output.output_type == "error"]
    printed = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    assert printed.count("green,") == 3
    assert sum("image/png" in output.get("data", {}) for output in outputs) == 2


def test_the_stored_notebook_holds_its_outputs():
    # The site renders the notebook with the outputs it is stored with (docs/conf.py runs nothing)
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    check_outputs(notebook)
    # ... from the full training budget: asked for green, the model collects the map's 20 per episode
    printed = "".join(output.get("text", "") for cell in notebook.cells for output in cell.get("outputs", []))
    assert "goal [1.0, 0.0]: 20.0 green" in printed


def test_the_example_notebook_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("SB3_DFP_NOTEBOOK_STEPS", "1500")
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(notebook, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    check_outputs(notebook)
    assert (tmp_path / "policy_green.png").exists() and os.path.getsize(tmp_path / "predictions.png") > 10_000
