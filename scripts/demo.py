"""The demo behind `make demo`: the whole study on the bundled default walker set.

default walkers → eigenwalker space → schedule (6 observers, 3 per scale) → every session answered by
the simulated observer without a window → analysis (tables, axes, figures, report) → viewer.

Every step is one of the project's own commands, printed before it runs, so the demo doubles as a
worked example. The commands run in this one process (``eigenwalkers.cli.main``, which the
``eigenwalkers`` command calls), so the libraries are imported once rather than by many processes;
the six observers' sessions are one ``run --all-observers`` command.
Each run writes into a new folder ``demo-output/run-<date>-<time>/``; nothing of an earlier run is
touched.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCALES = "happy:sad,nervous:relaxed"


def run(*args: str) -> None:
    """Run one ``eigenwalkers`` command here, in this process, echoing it, and stop the demo if
    it fails."""
    from eigenwalkers.cli import main as eigenwalkers

    shown = [str(Path(a).relative_to(ROOT)) if a.startswith(str(ROOT)) else a for a in args]
    print("\n$ eigenwalkers " + " ".join(shown), flush=True)
    status = eigenwalkers(list(args))
    sys.stdout.flush()
    if status:
        sys.exit(f"demo: the command above failed with exit status {status}")


def _rows(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def headline(folder: Path) -> list[str]:
    """The numbers a reader wants first: reliability per scale, each axis's leave-one-out figure."""
    lines = ["reliability of the mean ratings (ICC(2,k) over observers, all viewpoints):"]
    for row in _rows(folder / "analysis" / "reliability.csv"):
        if row["viewpoint"] == "all":
            lines.append(f"  {row['scale']:<16} ICC(2,k) = {float(row['icc2_k']):.2f} "
                         f"[{float(row['icc2_k_low']):.2f}, {float(row['icc2_k_high']):.2f}]"
                         f", Cronbach's α = {float(row['cronbach_alpha']):.2f}")
    from stimuli.axes import read_axes

    marks = {axis.name: axis.metrics.weakness_label()  # the table's mark: not significant, …
             for axis in read_axes(folder / "analysis" / "axes.json").axes}
    lines.append("axes (leave-one-out prediction of each walker from the others):")
    for row in _rows(folder / "analysis" / "axis_metrics.csv"):
        if row["loo_accuracy"]:
            loo = f"{100 * float(row['loo_accuracy']):.1f}% classified correctly"
        else:
            loo = f"r = {float(row['loo_r']):+.2f}"
        p = ""
        if row["permutation_p"]:
            p = f", permutation {row['permutation_p_text']}"  # as the table: p < 0.001
        mark = marks.get(row["axis"])
        lines.append(f"  {row['axis']:<16} {loo}{p}" + (f"   {mark.upper()}" if mark else ""))
    return lines


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="run folder (default: demo-output/run-<time>)")
    parser.add_argument("--observers", type=int, default=6)
    parser.add_argument("--permutations", type=int, default=1000)
    parser.add_argument("--no-animations", action="store_true", help="skip the GIFs (faster)")
    args = parser.parse_args(argv)

    started = time.monotonic()
    folder = args.out or ROOT / "demo-output" / time.strftime("run-%Y%m%d-%H%M%S")
    try:
        folder.mkdir(parents=True)  # a new folder: an earlier run's is never reused
    except FileExistsError:
        sys.exit(f"demo: {folder} exists; the demo writes each run into a new folder.")
    from stimuli.population import ensure_default_set

    walkers, made = ensure_default_set()
    print(f"{'generated' if made else 'using'} the default walker set (80 synthetic walkers; "
          f"what it is: {walkers / 'README.md'})")

    run("fit", str(walkers), "--out", str(folder / "model"))
    run("schedule", "--observers", str(args.observers), "--scales", SCALES,
        "--seed", "1", "--counterbalance-labels", "--out", str(folder / "schedule.csv"))
    observers = sorted({row["observer"] for row in _rows(folder / "schedule.csv")})
    run("run", "--schedule", str(folder / "schedule.csv"), "--all-observers", "--walkers",
        str(walkers), "--data-dir", str(folder / "ratings"), "--simulate", "--no-window")
    analysis = ["analyse", "--ratings", str(folder / "ratings"), "--walkers",
                str(walkers), "--out", str(folder / "analysis"), "--include-simulated",
                "--permutations", str(args.permutations)]
    run(*analysis, *(["--no-animations"] if args.no_animations else []))
    run("viewer", "--walkers", str(walkers), "--axes",
        str(folder / "analysis" / "axes.json"), "--out", str(folder / "viewer.html"))

    print("\n" + "=" * 78)
    print(f"demo finished in {time.monotonic() - started:.0f} s: {len(observers)} simulated "
          f"observers rated the 80 default walkers ({SCALES}) from 0°, 30° and 90°.")
    for line in headline(folder):
        print(line)
    print(f"report:  {folder / 'analysis' / 'report.html'}")
    print(f"viewer:  {folder / 'viewer.html'}   (open in a browser; no network needed)")
    print(f"ratings: {folder / 'ratings'}   (one CSV + JSON sidecar per session)")
    print("The ratings come from simulated observers: the numbers show that the pipeline recovers "
          "what the\ngenerator planted, not how people see these walkers.")


if __name__ == "__main__":
    main()
