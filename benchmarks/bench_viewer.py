"""How long a mission page takes to draw in headless Chromium, against a blank page.

    python benchmarks/bench_viewer.py [FOLDER] [--rounds 5]

FOLDER is a `vinescout mission` (or `vinescout fly`) output folder holding index.html
(default ``out/mission``, what the README's first command writes). Each round opens the
page from disk in a fresh tab and waits until the replay has drawn the time its slider
shows (``window.vinescoutViewer.state.drawnT === state.t``, what the browser tests wait
for); the baseline is a blank local page opened the same way, so the ratio is the
page's own cost over the browser's. Rounds alternate page and baseline; medians are
printed with the machine. Needs Playwright (``pip install -e '.[test]'``) and a Chromium
(``$VINESCOUT_CHROMIUM``, or chromium on PATH).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
READY = "() => { const v = window.vinescoutViewer; return !!v && v.state.drawnT === v.state.t; }"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", nargs="?", default="out/mission", type=Path)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args(argv)
    page_file = a.folder / "index.html"
    if not page_file.is_file():
        print(f"error: {page_file}: no such page (run `vinescout mission --out {a.folder}` first)", file=sys.stderr)
        return 2
    if a.rounds < 1:
        ap.error("--rounds must be >= 1")
    exe = os.environ.get("VINESCOUT_CHROMIUM") or next((p for p in map(shutil.which, BROWSERS) if p), None)
    if exe is None:
        print(f"error: no Chromium found ({', '.join(BROWSERS)} on PATH, or set VINESCOUT_CHROMIUM)", file=sys.stderr)
        return 2
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("error: playwright is not installed (pip install -e '.[test]')", file=sys.stderr)
        return 2

    with tempfile.TemporaryDirectory() as tmp:
        blank = Path(tmp) / "blank.html"
        blank.write_text("<!doctype html><html><body><p>blank</p>"
                         "<script>window.vinescoutViewer = {state: {t: 0, drawnT: 0}};</script></body></html>")
        urls = {"page": page_file.resolve().as_uri(), "blank": blank.resolve().as_uri()}
        times: dict[str, list[float]] = {k: [] for k in urls}
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=exe, headless=True, args=["--no-sandbox", "--disable-gpu"])
            for _ in range(a.rounds):
                for name, url in urls.items():
                    tab = browser.new_page(viewport={"width": 1280, "height": 800})
                    t0 = time.perf_counter()
                    tab.goto(url)
                    tab.wait_for_function(READY, timeout=120_000)
                    times[name].append(time.perf_counter() - t0)
                    tab.close()
            browser.close()
    med = {k: statistics.median(v) for k, v in times.items()}
    mb = page_file.stat().st_size / 1e6
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; browser {exe}")
    print(f"{page_file} ({mb:.1f} MB): drawn in {med['page']:.2f} s (median of {a.rounds}; "
          f"all {', '.join(f'{t:.2f}' for t in times['page'])})")
    print(f"baseline, a blank local page: {med['blank']:.3f} s; page / blank = {med['page'] / med['blank']:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
