"""The built site: strict and warning-free, self-contained (nothing fetched from the network, no
local link to a missing file), its dated notes moved out of the way and linked from Results, and
its API reference covering every public name of the package."""
from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import taichi_vox
from docs_site import DOCS

# Attributes through which a page makes the browser fetch something (an <a href> is a link the
# reader may follow, not a fetch).
FETCHING = {("script", "src"), ("link", "href"), ("img", "src"), ("iframe", "src"), ("source", "src"),
            ("video", "src"), ("audio", "src"), ("embed", "src"), ("object", "data")}


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.fetches, self.links = [], []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if value is None:
                continue
            if (tag, name) in FETCHING:
                self.fetches.append(value)
            elif tag == "a" and name == "href":
                self.links.append(value)
            elif name == "style":
                self.fetches += re.findall(r"url\(['\"]?([^'\")]+)", value)


def _refs(page: Path) -> _Refs:
    refs = _Refs()
    refs.feed(page.read_text(encoding="utf-8"))
    return refs


def _is_remote(url: str) -> bool:
    return urlsplit(url).scheme in ("http", "https") or url.startswith("//")


def test_build_is_clean(built_site):
    warnings = [line for line in built_site.log.splitlines() if line.startswith(("WARNING", "ERROR"))]
    assert not warnings, warnings
    for page in ("index.html", "reference/cli.html", "reference/api.html", "tutorials/paper-experiment.html"):
        assert (built_site.path / page).is_file(), page


def test_pages_fetch_nothing_from_the_network(built_site):
    pages = sorted(built_site.path.rglob("*.html"))
    assert len(pages) > 20
    remote = {f"{p.relative_to(built_site.path)}: {url}" for p in pages for url in _refs(p).fetches if _is_remote(url)}
    assert not remote, sorted(remote)
    for css in built_site.path.rglob("*.css"):  # web fonts and the like
        urls = re.findall(r"url\(['\"]?([^'\")]+)", css.read_text(encoding="utf-8"))
        assert not [u for u in urls if _is_remote(u)], css


def test_local_links_and_assets_exist(built_site):
    missing = []
    # 404.html is for a web server, which serves it at any missing path: its links are absolute
    for page in (p for p in built_site.path.rglob("*.html") if p.name != "404.html"):
        refs = _refs(page)
        for url in refs.fetches + refs.links:
            parts = urlsplit(url)
            if parts.scheme or url.startswith(("#", "//", "mailto:", "data:")) or not parts.path:
                continue
            target = (page.parent / unquote(parts.path)).resolve()
            if not target.exists():
                missing.append(f"{page.relative_to(built_site.path)} -> {url}")
    assert not missing, missing


def test_dated_notes_live_in_notes_and_results_link_them(built_site):
    top = sorted(p.name for p in DOCS.glob("*.md"))
    dated = [n for n in top if n.startswith("results-") or n.endswith("-report.md") or n.startswith("throughput")]
    assert not dated, f"dated logs belong in docs/notes/: {dated}"
    notes = sorted(p.name for p in (DOCS / "notes").glob("*.md"))
    assert notes
    linked = set()
    for page in (built_site.path / "results").glob("*.html"):
        linked |= {Path(urlsplit(u).path).name for u in _refs(page).links if "notes/" in u}
    unlinked = [n for n in notes if n.replace(".md", ".html") not in linked]
    assert not unlinked, f"notes no results page links: {unlinked}"


def test_api_reference_documents_every_public_name(built_site):
    html = (built_site.path / "reference" / "api.html").read_text(encoding="utf-8")
    ids = set(re.findall(r'id="([\w.]+)"', html))
    undocumented = [name for name in taichi_vox.__all__ if name != "__version__"
                    and not any(i == name or i.endswith("." + name) for i in ids)]
    assert not undocumented, undocumented
    assert "__version__" in html
    for name in ("taichi_vox.evaluation.evaluate", "taichi_vox.gym.vector.VoxelVectorEnv"):
        assert name in ids, name


def test_results_pages_show_their_table_first():
    """A results page opens with its current table: no code block or figure comes before it."""
    pages = sorted(p for p in (DOCS / "results").glob("*.md") if p.name != "index.md")
    assert pages
    for page in pages:
        lines = page.read_text(encoding="utf-8").splitlines()
        first_table = next((i for i, line in enumerate(lines) if line.startswith("|")), None)
        assert first_table is not None, f"{page.name} has no table"
        before = [line for line in lines[:first_table] if line.startswith(("```", "!["))]
        assert not before, f"{page.name}: {before[0]!r} comes before the current table"
