"""The built site in a real browser, opened from a file:// path with the network blocked: the
index, a tutorial and the CLI reference load with no console error, no page error and no
request that leaves the site's own files; their navigation works without a server.

Screenshots of the three pages are written to $TVOX_DOCS_SCREENSHOTS when that names a
directory (`TVOX_DOCS_SCREENSHOTS=/tmp/shots python -m pytest tests/docs/test_docs_browser.py`).
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

sync_api = pytest.importorskip("playwright.sync_api")
CHROMIUM = "/usr/bin/chromium"
if not Path(CHROMIUM).exists():
    pytest.skip(f"{CHROMIUM} (Debian's chromium package) is not installed", allow_module_level=True)

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
PAGES = {"index": "index.html", "tutorial": "tutorials/paper-experiment.html", "cli": "reference/cli.html"}


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def _open(browser, path: Path):
    """The page at `path`, and what it logged and tried to fetch beyond file://."""
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    errors, blocked = [], []
    page.on("console", lambda m: errors.append(f"console {m.type}: {m.text}") if m.type in ("error", "warning") else None)
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))

    def route(r):
        if r.request.url.startswith("file://"):
            r.continue_()
        else:
            blocked.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.goto(path.as_uri(), wait_until="load")
    page.wait_for_timeout(500)  # the theme's scripts run after load
    return context, page, errors, blocked


@pytest.mark.parametrize("name", list(PAGES))
def test_page_opens_offline_without_errors(browser, built_site, name):
    context, page, errors, blocked = _open(browser, built_site.path / PAGES[name])
    try:
        assert not errors, errors
        assert not blocked, f"{PAGES[name]} tried to fetch {blocked}"
        assert page.query_selector("nav.md-nav") is not None, "the theme's navigation did not render"
        assert page.evaluate("document.fonts.check('12px sans-serif')")
        shots = os.environ.get("TVOX_DOCS_SCREENSHOTS")
        if shots:
            Path(shots).mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(Path(shots) / f"docs-{name}.png"), full_page=False)
    finally:
        context.close()


def test_navigation_follows_links_from_file(browser, built_site):
    """A click on a navigation entry opens that page's file (no directory URLs under file://)."""
    context, page, errors, blocked = _open(browser, built_site.path / "index.html")
    try:
        page.click("a.md-nav__link[href$='getting-started.html']")
        page.wait_for_load_state("load")
        assert page.url.endswith("/getting-started.html"), page.url
        assert "Getting started" in page.title()
        assert not errors and not blocked, (errors, blocked)
    finally:
        context.close()


def test_search_works_from_file(browser, built_site):
    """The search box finds pages with the site opened from disk: its worker runs through
    docs/javascripts/file-worker.js (browsers refuse a Worker from a file:// URL)."""
    context, page, errors, blocked = _open(browser, built_site.path / "index.html")
    try:
        page.keyboard.press("s")  # the theme's shortcut to the search box
        page.keyboard.type("click commands")
        meta = page.wait_for_selector(".md-search-result__meta:has-text('matching')", timeout=15_000)
        assert "matching" in meta.inner_text(), meta.inner_text()
        hrefs = page.eval_on_selector_all(".md-search-result__link", "els => els.map(e => e.href)")
        assert any(h.endswith("reference/cli.html") for h in hrefs), hrefs
        assert not errors and not blocked, (errors, blocked)
    finally:
        context.close()
