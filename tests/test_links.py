"""
Every internal link of the README and the documentation leads to a file (and a heading) that
exists, and the package's version is the CHANGELOG's latest release.
"""

import re
from pathlib import Path

import pytest

import sb3_dfp

ROOT = Path(__file__).parent.parent
PAGES = [
    ROOT / "README.md",
    ROOT / "CONTRIBUTING.md",
    *sorted((ROOT / "docs").rglob("*.md")),
    *sorted((ROOT / "docs").rglob("*.rst")),
]
PAGES = [page for page in PAGES if "_build" not in page.parts and "results" not in page.relative_to(ROOT).parts]
# Markdown links and images; MyST's "path:" form links a file the site does not build
MARKDOWN_LINK = re.compile(r"\]\((?:path:)?([^)\s]+)\)")
RST_DOC = re.compile(r":doc:`(?:[^`<]*<)?([^`>]+)>?`")


def heading_anchors(page: Path) -> set[str]:
    """The anchors GitHub gives a Markdown page's headings."""
    anchors = set()
    for heading in re.findall(r"^#+ (.+)$", page.read_text(), re.M):
        anchors.add(re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-"))
    return anchors


def internal_links(page: Path) -> list[str]:
    text = page.read_text()
    links = MARKDOWN_LINK.findall(text) + [f"{target}.rst" for target in RST_DOC.findall(text)]
    return [link for link in links if not re.match(r"[a-z]+:", link)]


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(ROOT)))
def test_internal_links_resolve(page):
    broken = []
    for link in internal_links(page):
        path, _, anchor = link.partition("#")
        target = (page.parent / path).resolve() if path else page
        if link.endswith(".rst") and not target.exists():
            # A :doc: target is relative to the page, or to docs/ when it starts with a slash
            target = target.with_suffix(".md")
        if not target.exists():
            broken.append(link)
        elif anchor and target.suffix == ".md" and anchor not in heading_anchors(target):
            broken.append(link)
    assert not broken, f"{page.relative_to(ROOT)} links to what does not exist: {broken}"


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(ROOT)))
def test_path_links_name_files(page):
    # MyST copies a "path:" target into the site as a download: a folder fails the docs build
    folders = [link for link in re.findall(r"\]\(path:([^)\s]+)\)", page.read_text()) if (page.parent / link).is_dir()]
    assert not folders, f"{page.relative_to(ROOT)} links folders as downloads: {folders}"


def test_the_package_version_is_the_changelogs_latest_release():
    latest = re.search(r"^## (\S+)", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert latest is not None and sb3_dfp.__version__ == latest.group(1)
