"""Size and load time of `tvox view`'s page for a 4-setting x 10-seed grid.

The grid is `tests/analysis/view_grids.write_view_grid`'s (W5, W7, B5, B7 x fixed/modular x 10
seeds, plus the retrain runs on their champion bodies: 160 runs): synthetic histories, but valid
champion bodies (random modular weights) whose 500-step episodes `write_view` really simulates,
one batched simulation per env x controller. Prints the time to build the page, its size with
the replay tracks as stored (quantised, delta-encoded, varints, deflated, base64) against two
baselines measured on the same tracks: the positions as JSON numbers (3 decimals) and the
varints without deflate, and, when Debian's chromium and playwright are installed, the time
from navigation start until the page is drawn and its first replays decoded (cold and warm).

    python bench/view_page.py [--out /tmp/view_bench] [--every 4] [--seeds 10]
"""
from __future__ import annotations

import argparse
import base64
import json
import sys
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "analysis"))  # the grid writer the browser tests use

from view_grids import write_view_grid  # noqa: E402

from taichi_vox.analysis import view as V  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def page_data(page: Path) -> dict:
    text = page.read_text(encoding="utf-8")
    return json.loads(text.split('type="application/json">', 1)[1].split("</script>", 1)[0])


def track_sizes(data: dict) -> dict:
    """Bytes of every replay track as stored, as undeflated varints (base64) and as JSON numbers."""
    out = {"stored": 0, "varints": 0, "json": 0, "robot": 0, "world": 0}
    for r in data["replays"]:
        dyn = len(data["worlds"][r["env"]]["dynamic"])
        for key, points in (("track", r["points"]), ("world_track", dyn)):
            text = r[key]
            if not text:
                continue
            pos = V.decode_track(text, r["frames"], points, r["quantum"])
            raw = zlib.decompress(base64.b64decode(text))
            out["stored"] += len(text)
            out["robot" if key == "track" else "world"] += len(text)
            out["varints"] += len(base64.b64encode(raw))
            out["json"] += len(json.dumps(np.round(pos, 3).tolist(), separators=(",", ":")))
    return out


def load_times(page: Path, repeats: int = 2) -> list[float] | None:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    if not Path(CHROMIUM).exists():
        return None
    times = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        for _ in range(repeats):
            ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
            tab = ctx.new_page()
            tab.goto(page.as_uri())
            tab.wait_for_function("document.body.dataset.ready === '1'", timeout=60_000)
            times.append(tab.evaluate("performance.getEntriesByName('tvox-ready')[0].startTime") / 1000)
            ctx.close()
        browser.close()
    return times


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="Where to write the grid and the page (default: a temp dir).")
    ap.add_argument("--every", type=int, default=V.DEFAULT_EVERY, help="Env steps between replay frames.")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--arch", default="cpu")
    args = ap.parse_args()
    root = args.out or Path(tempfile.mkdtemp(prefix="view_bench_"))
    grid = write_view_grid(root / "grid", seeds=range(1, args.seeds + 1))
    t0 = time.perf_counter()
    page = V.write_view(grid, root / "view.html", every=args.every, arch=args.arch)
    build = time.perf_counter() - t0
    data = page_data(page)
    sizes = track_sizes(data)
    total = page.stat().st_size
    other = total - sizes["stored"]
    print(f"grid: {len(data['runs'])} runs, {len(data['replays'])} replays of "
          f"{data['replays'][0]['frames']} frames (a frame every {args.every} steps); page built in {build:.1f} s")
    print()
    print("| replay tracks stored as | tracks (MB) | page (MB) | page vs JSON numbers |")
    print("|---|---|---|---|")
    base = other + sizes["json"]
    for name, key in (("JSON numbers, 3 decimals (baseline)", "json"), ("varints, base64 (no deflate)", "varints"),
                      ("varints, deflated, base64 (tvox view)", "stored")):
        page_mb = (other + sizes[key]) / 1e6
        print(f"| {name} | {sizes[key] / 1e6:.2f} | {page_mb:.2f} | {(other + sizes[key]) / base:.3f} |")
    print()
    print(f"as written: {total / 1e6:.2f} MB = robot tracks {sizes['robot'] / 1e6:.2f} + moving world points "
          f"{sizes['world'] / 1e6:.2f} + everything else {other / 1e6:.2f}")
    times = load_times(page)
    if times is None:
        print("load time: skipped (needs playwright and /usr/bin/chromium)")
    else:
        print("load time (navigation start -> drawn, first replays decoded): "
              + " / ".join(f"{t:.2f} s" for t in times) + " (cold / warm)")


if __name__ == "__main__":
    main()
