"""Sphinx configuration of the sb3-dfp documentation (``make docs``)."""

from pathlib import Path

project = "sb3-dfp"
author = "sb3-dfp contributors"
release = (Path(__file__).parent.parent / "sb3_dfp" / "version.txt").read_text().strip()

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.doctest",
    "sphinx.ext.viewcode",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
# The results' own notes are linked from the algorithm pages, not pages of the site
exclude_patterns = ["_build", "results/*.md", "examples/.ipynb_checkpoints"]
# The algorithm pages link the raw results (JSON lines, npz) next to them
myst_url_schemes = ["http", "https"]
suppress_warnings = ["myst.xref_missing"]
html_theme = "sphinx_rtd_theme"
html_title = f"sb3-dfp {release}"
autodoc_member_order = "bysource"
# Gymnasium's and SB3's docstrings are not all reST: our methods show their own only
autodoc_inherit_docstrings = False
autodoc_default_options = {"members": True, "show-inheritance": True}
# The doctest builder runs the guide's examples with one torch thread, as the tests do
doctest_global_setup = "import torch; torch.set_num_threads(1)"
