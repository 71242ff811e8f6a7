"""`tvox view`'s page in a real browser: Debian's headless Chromium driven by playwright.

One browser for the module. Every page is opened with the network blocked (every request that
is not for the page's own file is aborted and recorded). Pages: the stored real grid
(tests/data/grid_v0_1_0, champions re-simulated), the same grid with one damaged run, and a
synthetic 4-setting x 10-seed grid (`view_grids.write_view_grid`: synthetic histories, real
500-step champion replays) for the load time, the replay animation and the README screenshots
(copied to $TVOX_VIEW_SCREENSHOTS when that names a directory, e.g. figures/view).
"""
import os
import shutil
import threading
import time
from pathlib import Path

import pytest

from taichi_vox.analysis import view as V
from taichi_vox.analysis.runs import load_runs

sync_api = pytest.importorskip("playwright.sync_api")
CHROMIUM = "/usr/bin/chromium"
if not Path(CHROMIUM).exists():
    pytest.skip(f"{CHROMIUM} (Debian's chromium package) is not installed", allow_module_level=True)

from view_grids import write_synthetic_view, write_view_grid  # noqa: E402

GRID = Path(__file__).resolve().parents[1] / "data" / "grid_v0_1_0"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
LOAD_LIMIT_S = 2.0
SIZE_LIMIT_BYTES = 5_000_000


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


class Opened:
    """A page opened offline, with what it logged and what it tried to fetch."""

    def __init__(self, browser, url: str, allow_prefix: str | None = None, viewport=(1280, 900)):
        self.context = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]})
        self.page = self.context.new_page()
        self.errors, self.blocked = [], []
        self.page.on("console", lambda m: self.errors.append(f"console {m.type}: {m.text}")
                     if m.type in ("error", "warning") else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))

        def route(r):
            if r.request.url.startswith("file://") or (allow_prefix and r.request.url.startswith(allow_prefix)):
                r.continue_()
            else:
                self.blocked.append(r.request.url)
                r.abort()

        self.context.route("**/*", route)
        t0 = time.perf_counter()
        self.page.goto(url)
        self.page.wait_for_function("document.body.dataset.ready === '1'", timeout=20_000)
        self.wall_s = time.perf_counter() - t0  # with playwright's own overheads
        # navigation start -> everything drawn and the first replays decoded, as the page marks it
        self.load_s = self.page.evaluate("performance.getEntriesByName('tvox-ready')[0].startTime") / 1000

    def rows(self):
        return self.page.eval_on_selector_all(
            "#runs tbody tr:not([hidden])",
            "rows => rows.map(r => Object.fromEntries([...r.cells].map(c => [c.classList[c.classList.length - 1], c.textContent])))")

    def close(self):
        self.context.close()


@pytest.fixture(scope="module")
def grid_page(tmp_path_factory):
    root = tmp_path_factory.mktemp("view_browser")
    grid = root / "grid"
    shutil.copytree(GRID, grid, ignore=shutil.ignore_patterns("checkpoint"))
    return V.write_view(grid, root / "grid.html"), grid


@pytest.fixture(scope="module")
def big_page(tmp_path_factory):
    """The 4 x 10 grid's page with made-up 500-step replays (the load-time test)."""
    root = tmp_path_factory.mktemp("view_grid40") / "grid"
    return write_synthetic_view(root, root / "view.html"), root


@pytest.fixture(scope="module")
def real_page(tmp_path_factory):
    """W5 and B5, 2 seeds, champions simulated for real (200 steps): the animation and the screenshots."""
    root = write_view_grid(tmp_path_factory.mktemp("view_real") / "grid", settings=(("walker", 5), ("bridge", 5)),
                           seeds=(1, 2), steps=200, generations=40)
    return V.write_view(root, root / "view.html"), root


@pytest.fixture(scope="module")
def opened_grid(browser, grid_page):
    o = Opened(browser, grid_page[0].as_uri())
    yield o
    o.close()


def test_page_loads_offline_without_errors(opened_grid):
    assert opened_grid.errors == []
    assert opened_grid.blocked == []
    assert opened_grid.page.title().startswith("taichi_vox")


def test_every_seed_and_its_champion_fitness_is_shown(opened_grid, grid_page):
    runs = load_runs(grid_page[1]).runs
    shown = {(r["experiment"], r["seed"], r["champion_fitness"]) for r in opened_grid.rows()}
    expected = {(Path(r.path).parent.name, str(r.seed), f"{r.champion_fitness:.3f}") for r in runs.itertuples()}
    assert shown == expected and len(shown) == 8
    assert opened_grid.page.locator("#claims tbody tr").count() == 5  # the paper's claims on W5


def test_sorting_the_runs_table(opened_grid):
    page = opened_grid.page
    header = page.locator('#runs th[data-key="champion_fitness"]')
    header.click()
    up = [float(r["champion_fitness"]) for r in opened_grid.rows()]
    assert up == sorted(up) and up != [float(r) for r in sorted(map(str, up), reverse=True)]
    assert header.get_attribute("aria-sort") == "ascending"
    header.click()
    down = [float(r["champion_fitness"]) for r in opened_grid.rows()]
    assert down == sorted(up, reverse=True) and header.get_attribute("aria-sort") == "descending"
    page.locator('#runs th[data-key="experiment"]').click()
    names = [r["experiment"] for r in opened_grid.rows()]
    assert names == sorted(names)


def test_filtering_the_runs_table(opened_grid):
    page = opened_grid.page
    page.fill("#filter", "modular seed 2")
    rows = opened_grid.rows()
    assert len(rows) == 3 and all(r["seed"] == "2" and "modular" in r["experiment"] for r in rows)
    assert page.text_content("#count") == "3 of 8 shown"
    assert page.locator(".tile:not([hidden])").count() == 3
    page.fill("#filter", "")
    assert len(opened_grid.rows()) == 8


def test_curves_show_values_on_hover(opened_grid):
    page = opened_grid.page
    box = page.locator("#fitness-chart").bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.6, box["y"] + box["height"] * 0.5)
    tip = page.locator("#tooltip")
    assert tip.is_visible()
    text = tip.text_content()
    assert text.startswith("generation ") and "walker5-fixed (mean of 2): 4.8" in text


def test_replay_controls(opened_grid):
    page = opened_grid.page
    player = page.locator("#player-a")
    player.locator("button.play").click()  # pause
    assert player.locator("button.play").text_content() == "Play"
    player.locator("input.frame").fill("2")
    assert player.locator(".info").text_content().startswith("frame 3/")
    first = player.locator("canvas").screenshot()
    time.sleep(0.3)
    assert player.locator("canvas").screenshot() == first  # paused: nothing moves
    player.locator("input.frame").fill("0")
    assert player.locator("canvas").screenshot() != first
    row = page.locator("#runs tbody tr").nth(3)
    group, seed = row.locator("td.group").text_content(), row.locator("td.seed").text_content()
    row.locator("button", has_text="B").click()
    chosen = page.eval_on_selector("#player-b select.pick", "s => s.options[s.selectedIndex].text")
    assert chosen.startswith(f"W5 {group} seed {seed} ")
    player.locator("button.play").click()


def test_a_damaged_run_is_shown_with_a_note_and_the_others_still_shown(browser, tmp_path):
    grid = tmp_path / "grid"
    shutil.copytree(GRID, grid, ignore=shutil.ignore_patterns("checkpoint"))
    (grid / "retrain" / "walker5-fixed-retrain-modular" / "seed1" / "champion.json").write_text("{ not json")
    with pytest.warns(UserWarning, match="champion.json"):
        out = V.write_view(grid, tmp_path / "page.html")
    o = Opened(browser, out.as_uri())
    try:
        assert o.errors == [] and o.blocked == []
        rows = o.rows()
        bad = [r for r in rows if r["note"]]
        assert len(bad) == 1 and bad[0]["experiment"] == "walker5-fixed-retrain-modular" and bad[0]["seed"] == "1"
        assert "champion.json" in bad[0]["note"] and bad[0]["champion_fitness"] == "–"
        good = [r for r in rows if not r["note"]]
        assert len(good) == 7 and all(r["champion_fitness"] != "–" for r in good)
        assert o.page.locator("#player-a select.pick option").count() == 7
    finally:
        o.close()


def test_served_page_reloads_while_runs_are_written(browser, tmp_path):
    root = tmp_path / "runs"
    shutil.copytree(GRID / "coopt" / "walker5-fixed" / "seed1", root / "walker5-fixed" / "seed1")
    server = V.ViewServer(root, port=0, interval=0.3, replays=False)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    o = Opened(browser, server.url, allow_prefix=server.url)
    try:
        assert len(o.rows()) == 1
        shutil.copytree(GRID / "coopt" / "walker5-fixed" / "seed2", root / "walker5-fixed" / "seed2")
        o.page.wait_for_function("document.querySelectorAll('#runs tbody tr').length === 2 "
                                 "&& document.body.dataset.ready === '1'", timeout=15_000)
        assert o.errors == [] and o.blocked == []
    finally:
        o.close()
        server.shutdown()
        thread.join(5)


@pytest.mark.slow  # a 160-run grid written, its page loaded five times
def test_grid_of_4_settings_x_10_seeds_loads_fast(browser, big_page):
    path, _ = big_page
    size = path.stat().st_size
    assert size < SIZE_LIMIT_BYTES, f"page is {size / 1e6:.2f} MB"
    loads = []
    for _ in range(5):  # a cold load, then warm ones; the best of five must be fast (the machine may be busy)
        o = Opened(browser, path.as_uri(), viewport=(1400, 1000))
        loads.append(o.load_s)
        try:
            assert o.errors == [] and o.blocked == []
            assert len(o.rows()) == 160 and o.page.locator(".tile").count() == 160
        finally:
            o.close()
    print(f"\n4x10 grid page (synthetic replays): {size / 1e6:.2f} MB, ready "
          + " / ".join(f"{t:.2f} s" for t in loads) + " after navigation start")
    assert min(loads) < LOAD_LIMIT_S, loads


def _replay_index(page, label: str) -> int:
    return page.eval_on_selector("#player-a select.pick", "(s, l) => [...s.options].findIndex(o => o.text.startsWith(l))",
                                 label)


@pytest.mark.slow  # champions simulated for real, then 4 s of animation
def test_replay_canvas_moves_and_readme_screenshots(browser, real_page, tmp_path):
    path, _ = real_page
    o = Opened(browser, path.as_uri(), viewport=(1400, 1000))
    try:
        assert o.errors == [] and o.blocked == []
        time.sleep(1.0)
        shots = {"page.png": o.page.screenshot(full_page=False)}
        canvas = o.page.locator("#player-a canvas")
        before = canvas.screenshot()
        time.sleep(1.5)
        after = canvas.screenshot()
        assert before != after  # the champion moved
        a, b = _replay_index(o.page, "W5 modular seed 2"), _replay_index(o.page, "B5 fixed seed 1")
        assert a >= 0 and b >= 0
        o.page.locator("#player-a select.pick").select_option(index=a)
        o.page.locator("#player-b select.pick").select_option(index=b)
        o.page.click("#play-both")
        time.sleep(2.5)
        shots["replays.png"] = o.page.locator("#replay-section").screenshot()
        o.page.locator("#curves-section").scroll_into_view_if_needed()
        box = o.page.locator("#fitness-chart").bounding_box()
        o.page.mouse.move(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.45)
        assert o.page.locator("#tooltip").is_visible()
        shots["curves.png"] = o.page.screenshot(clip=_around(o.page, "#curves-section"))
        o.page.mouse.move(0, 0)
        o.page.locator("#bodies-section").scroll_into_view_if_needed()
        o.page.wait_for_timeout(500)  # tiles are drawn once they come near the screen
        shots["bodies.png"] = o.page.locator("#bodies-section").screenshot()
        target = os.environ.get("TVOX_VIEW_SCREENSHOTS")
        for name, png in shots.items():
            assert len(png) > 10_000, name
            (tmp_path / name).write_bytes(png)
            if target:
                Path(target).mkdir(parents=True, exist_ok=True)
                (Path(target) / name).write_bytes(png)
    finally:
        o.close()


def _around(page, selector: str) -> dict:
    """A clip of the page around `selector`, tall enough for the hover tooltip."""
    box = page.locator(selector).bounding_box()
    return {"x": box["x"], "y": box["y"], "width": box["width"], "height": box["height"] + 40}


def test_transfer_matrix_is_shown_when_present(browser, tmp_path):
    from analysis_fakes import write_run

    src, tgt = "Climber-v0", "Carrier-v0"
    for seed, (own, moved) in enumerate(((5.0, 3.5), (6.0, 4.0), (7.5, 9.0)), start=1):
        write_run(tmp_path / "runs" / "Climber-v0-5-fixed" / f"seed{seed}", env=src, size=5, controller="fixed",
                  seed=seed, best=(1.0, own))
        write_run(tmp_path / "runs" / f"Climber-v0-5-fixed-retrain-modular-on-{tgt}" / f"seed{seed}", env=tgt,
                  size=5, controller="modular", mode="retrain", seed=seed, best=(1.0, moved),
                  extra_config={"source": "Climber-v0-5-fixed", "source_env": src, "source_controller": "fixed",
                                "group": f"modular retrained on fixed bodies from {src}"})
        write_run(tmp_path / "runs" / "Climber-v0-5-fixed-retrain-modular" / f"seed{seed}", env=src, size=5,
                  controller="modular", mode="retrain", seed=seed, best=(1.0, own / 2),
                  extra_config={"source": "Climber-v0-5-fixed", "source_controller": "fixed"})
    out = V.write_view(tmp_path / "runs", tmp_path / "page.html", replays=False)
    o = Opened(browser, out.as_uri())
    try:
        assert o.errors == [] and o.blocked == []
        section = o.page.locator("#transfer-section")
        assert section.is_visible()
        table = section.locator("table.matrix")
        assert table.count() == 1 and table.locator("caption").text_content() == "modular on fixed bodies"
        cells = table.locator("td.cell").all_text_contents()
        # the diagonal: the same-task retrain (median 3.00), not the co-optimisation's own 6.00
        assert any(c.startswith("3.00 [") and "same-task retrain" in c for c in cells)
        assert not any(c.startswith("6.00 [") for c in cells)
        assert any(c.startswith("4.00 [") and "n = 3" in c for c in cells)  # median in the target task
        assert not o.page.locator("#claims-section").is_visible()  # no fixed-vs-modular co-optimisation
        assert o.page.text_content("#replay-section").count("No replays recorded.") == 1
    finally:
        o.close()
