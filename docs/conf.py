"""Sphinx configuration of the sb3-dfp documentation (``make docs``)."""

from pathlib import Path

project = "sb3-dfp"
author = "sb3-dfp contributors"
copyright = "2026, sb3-dfp contributors"  # noqa: A001 (Sphinx's name)
release = (Path(__file__).parent.parent / "sb3_dfp" / "version.txt").read_text().strip()

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.doctest",
    "sphinx.ext.viewcode",
    # MyST markdown, and the example notebook rendered with the outputs it is stored with
    "myst_nb",
]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
# The notebook's outputs are committed (tests/test_notebook.py checks them and runs it): no execution here
nb_execution_mode = "off"
# The results' own notes are linked from the algorithm pages, not pages of the site
exclude_patterns = ["_build", "results/*.md", "examples/.ipynb_checkpoints"]
# The algorithm pages link the raw results (JSON lines, npz) next to them
myst_url_schemes = ["http", "https"]
# The pages link the benchmark's sections by their headings' slugs (as GitHub renders them)
myst_heading_anchors = 3
html_theme = "sphinx_rtd_theme"
html_title = f"sb3-dfp {release}"
autodoc_member_order = "bysource"
# Gymnasium's and SB3's docstrings are not all reST: our methods show their own only
autodoc_inherit_docstrings = False
autodoc_default_options = {"members": True, "show-inheritance": True}
# The doctest builder runs the guide's examples with one torch thread, as the tests do
doctest_global_setup = "import torch; torch.set_num_threads(1)"
