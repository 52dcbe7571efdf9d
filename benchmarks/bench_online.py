"""Frame timing of the online study in headless Chromium: 7 s trials as an observer's browser runs them.

Exports a study of the default settings (7 s walkers, 3 s blanks, px_per_deg sizing) for a few
walkers, opens it with ``?simulate=1&keep_frames=1`` in Debian's Chromium (headless, as the tests
run it) and reads, per trial, every animation-frame interval of the walker's display and the
JavaScript time of each frame callback (posture, projection, drawing the 15 dots on the canvas).

Printed: the measured refresh period; per trial the frames shown and dropped (planned frames that
never appeared), the median, 99th percentile and longest frame interval; and over all frames the
JavaScript time per frame (median, p99, max) as a share of the frame budget.

Headless Chromium without a GPU draws in software and has no real display: its frames are paced by
its own timer, not by a monitor's vertical blank, so the figures show what the page's own work costs
and how regular a busy 2-core machine keeps the frames, not what an observer's monitor shows.

Run: ``.venv/bin/python benchmarks/bench_online.py [--trials 4] [--walkers 4]``
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from common import blas_configuration, machine_load

from experiment.formats.labels import parse_scales
from experiment.online.export import export_study
from experiment.online.study import build_study
from experiment.schedule import make_schedule
from experiment.settings import load_settings, replace_settings
from stimuli.population import read_default_set
from stimuli.walkerset import write_walker_set

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=4, help="7 s trials to time (default 4)")
    parser.add_argument("--walkers", type=int, default=4, help="walkers in the study (default 4)")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    print(blas_configuration())  # the browser does the work; Python only exports the study
    print(machine_load())
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        default = read_default_set()
        subset = type(default)(default.attributes.iloc[:args.walkers].reset_index(drop=True),
                               [default[w] for w in default.ids[:args.walkers]])
        write_walker_set(subset, root / "walkers")
        settings = replace_settings(load_settings(), online={"size": "px_per_deg"},
                                    simulated_observer={"trait": "weight_kg"})
        schedule = make_schedule(1, parse_scales("happy:sad"), settings.design.viewpoints_deg)
        study = build_study(schedule, subset, root / "walkers", settings)
        out = export_study(root / "study", study)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto((out / "index.html").as_uri() + "?observer=01&simulate=1&keep_frames=1")
            page.wait_for_function("window.eigenwalkersOnline.jsPsych !== undefined")
            started = time.monotonic()
            page.wait_for_function(
                f"window.eigenwalkersOnline.jsPsych.data.get().filter({{trial_type: "
                f"'eigenwalker-rating'}}).count() >= {args.trials}",
                timeout=(12 * args.trials + 30) * 1000, polling=500)
            elapsed = time.monotonic() - started
            trials = page.evaluate("window.eigenwalkersOnline.jsPsych.data.get().filter("
                                   "{trial_type: 'eigenwalker-rating'}).values()")[:args.trials]
            period = page.evaluate("window.eigenwalkersOnline.state.periodMs")
            agent = page.evaluate("navigator.userAgent")
            bare = page.evaluate("""() => new Promise(resolve => {  // the same page, no work
                const stamps = [];
                const step = now => { stamps.push(now);
                  if (now - stamps[0] < 7000) requestAnimationFrame(step); else resolve(stamps); };
                requestAnimationFrame(step); })""")
            browser.close()

    print(f"{agent}")
    print(f"measured refresh: {period:.3f} ms ({1000 / period:.2f} Hz); {args.trials} trials of "
          f"7 s in {elapsed:.0f} s")
    print(f"{'trial':>5} {'frames':>7} {'dropped':>8} {'interval median':>16} {'p99':>7} "
          f"{'longest':>8}  (ms)")
    js = []
    for k, t in enumerate(trials, start=1):
        iv = np.asarray(t["frame_intervals_ms"])
        js += t["js_ms"]
        print(f"{k:>5} {t['n_frames']:>7} {t['n_dropped']:>8} {np.median(iv):>16.2f} "
              f"{np.percentile(iv, 99):>7.2f} {iv.max():>8.2f}")
    bare_iv = np.diff(bare)
    skipped = int(np.sum(np.maximum(np.round(bare_iv / period) - 1, 0)))
    print(f"{'bare':>5} {len(bare):>7} {skipped:>8} {np.median(bare_iv):>16.2f} "
          f"{np.percentile(bare_iv, 99):>7.2f} {bare_iv.max():>8.2f}  (7 s of empty "
          "requestAnimationFrame callbacks after the trials, for comparison)")
    print(machine_load())
    js = np.asarray(js)
    print(f"JavaScript per frame over {len(js)} frames: median {np.median(js):.3f} ms, p99 "
          f"{np.percentile(js, 99):.3f} ms, max {js.max():.3f} ms; p99 is "
          f"{100 * np.percentile(js, 99) / period:.1f}% of the {period:.2f} ms frame budget")


if __name__ == "__main__":
    main()
