"""Time of ``make demo`` with the venv and the default walker set present: the demo script, run whole.

Runs ``scripts/demo.py`` (what ``make demo`` runs once the venv and the bundled default set exist)
``--repeats`` times in fresh processes, each into a new temporary folder, and prints per run its
wall time, its CPU time (user + system, of the process and of the processes it started: the demo
runs its commands in one process with one BLAS thread, and the analysis draws its figures in
worker processes forked from it, one a core, at most 4) and its peak memory, then the medians and
the load average. On an idle machine the wall time is below the CPU time (the figures take two
cores); on a busy one, the CPU time is what compares across runs. ``--no-animations`` times it
without the GIFs (``--repeats`` runs of each, alternating, and the ratio).

Run: ``.venv/bin/python benchmarks/bench_demo.py [--repeats 1] [--no-animations]``
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import blas_configuration, machine_load

ROOT = Path(__file__).resolve().parents[1]


def run_demo(folder: Path, *options: str) -> dict:
    """Wall and CPU seconds and peak memory (MiB) of one demo run in a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, str(ROOT / "scripts" / "demo.py"), "--out", str(folder),
                    *options], check=True, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    # ru_maxrss of the children is the largest of any child so far
    return {"wall": wall, "cpu": cpu, "peak": after.ru_maxrss / 1024}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--no-animations", action="store_true",
                        help="also time the demo without GIFs, alternating with the full demo")
    args = parser.parse_args()
    import numpy  # noqa: F401  (the libraries the demo loads, for threadpoolctl to list them)
    import scipy.linalg  # noqa: F401

    print(blas_configuration())
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(unset)')} (the demo's "
          "commands limit BLAS to one thread themselves)")
    from analysis.workers import default_workers

    print(f"figures drawn by {default_workers()} worker process(es) (analysis.workers; their "
          "CPU time is in the demo's)")
    print(machine_load())
    variants = {"make demo": ()}
    if args.no_animations:
        variants["make demo, --no-animations"] = ("--no-animations",)
    runs: dict[str, list[dict]] = {name: [] for name in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for name, options in variants.items():
                result = run_demo(Path(tmp) / f"run-{repeat}-{len(runs[name])}-{len(options)}",
                                  *options)
                runs[name].append(result)
                print(f"  {name:<28} wall {result['wall']:6.1f} s   CPU {result['cpu']:6.1f} s   "
                      f"(peak of the processes so far {result['peak']:.0f} MiB)", flush=True)
    print(f"\nmedian of {args.repeats} run(s):")
    medians = {}
    for name, results in runs.items():
        medians[name] = {k: statistics.median(r[k] for r in results) for k in ("wall", "cpu")}
        print(f"  {name:<28} wall {medians[name]['wall']:6.1f} s   CPU {medians[name]['cpu']:6.1f} s")
    if len(medians) == 2:
        full, lean = medians.values()
        print(f"  the GIFs take {full['cpu'] - lean['cpu']:.1f} s of CPU "
              f"({full['cpu'] / lean['cpu']:.2f}x the CPU time without them)")
    print(machine_load())


if __name__ == "__main__":
    main()
