"""Time and peak memory of a whole analysis, from the seed's study size to an online one.

Each case is a study of simulated observers (half on each of two scales, every walker once per
session, three sessions from 0°, 30° and 90°) of N random walkers (10 gait cycles at 120 Hz),
written to a temporary folder first (or ``--keep``'s, which is then only read). The analysis
(``analysis.pipeline.run_analysis``, 1,000 permutations per axis) and writing its tables,
axes.json and report without figures (``analysis.output.write_outputs``, into a temporary folder)
then run in a fresh process, which reports the time of each stage (wall time) and its own peak
memory (imports included), and the CPU time of the whole (one BLAS thread: the time on one core of
its own, however busy the machine). Cases (``--cases``, observers x walkers):

- ``6x80``: the seed's study; ``6x800``: ten times the walkers; ``1000x80``: an online study.

With ``--figures`` the first case's PNG figures and GIF animations are timed too. Figures are
medians over ``--repeats`` runs (the processes of a case alternate with the other cases').
With ``--clock cpu`` every stage is timed in CPU time of the process instead of wall time (the
pipeline's stage clock is replaced by ``time.process_time``): on a busy machine, the time each
stage needs on one core of its own.

Run: ``.venv/bin/python benchmarks/bench_analysis.py [--cases 6x80 6x800 1000x80] [--threads 1]
[--repeats 1] [--keep DIR] [--clock wall|cpu]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import add_options, blas_configuration, blas_threads, machine_load

CHILD = """
import json, resource, sys, tempfile, time
sys.path.insert(0, {here!r})
from common import blas_threads
from pathlib import Path
folder, permutations = Path(sys.argv[1]), int(sys.argv[2])
threads, figures, cpu = int(sys.argv[3]), sys.argv[4] == "1", sys.argv[5] == "cpu"
clock = time.process_time if cpu else time.perf_counter
with blas_threads(threads), tempfile.TemporaryDirectory() as scratch:
    outputs = Path(scratch)  # the study folder is only read
    from analysis.output import write_outputs
    from analysis.pipeline import run_analysis
    if cpu:
        import types
        import analysis.pipeline
        analysis.pipeline.time = types.SimpleNamespace(perf_counter=time.process_time)
    start, start_cpu = clock(), time.process_time()
    analysis = run_analysis(folder / "ratings", folder / "walkers", n_permutations=permutations,
                            include_simulated=True, progress=False)
    compute = clock() - start
    start = clock()
    write_outputs(analysis, outputs / "out", figures=False)
    timings = dict(analysis.timings, **{{"write tables+report": clock() - start}})
    timings["total (no figures)"] = compute + timings["write tables+report"]
    timings["CPU total (no figures)"] = time.process_time() - start_cpu
    if figures:
        start = clock()
        write_outputs(analysis, outputs / "png", figures=True, animations=False)
        timings["PNG figures (extra)"] = clock() - start - timings["write tables+report"]
        start = clock()
        write_outputs(analysis, outputs / "gif", figures=True, animations=True)
        timings["GIF animations (extra)"] = (clock() - start
            - timings["PNG figures (extra)"] - timings["write tables+report"])
print(json.dumps({{"timings": timings, "ratings": int(len(analysis.ratings.trials)),
                  "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""


def make_study(folder: Path, n_observers: int, n_walkers: int) -> None:
    from analysis.testing import simulate_study
    from stimuli.testing import example_walker_set
    from stimuli.walkerset import write_walker_set

    walkers = write_walker_set(example_walker_set(n_walkers, seed=1, n_cycles=10),
                               folder / "walkers")
    rng = np.random.default_rng(0)
    ids = [f"w{i + 1:03d}" for i in range(n_walkers)]
    traits = {"happy:sad": rng.normal(size=n_walkers), "nervous:relaxed": rng.normal(size=n_walkers)}
    simulate_study(folder / "ratings", ids, traits, observers_per_scale=max(1, n_observers // 2),
                   seed=2, walker_set_dir=walkers)


def run_case(folder: Path, permutations: int, threads: int, figures: bool, clock: str = "wall"
             ) -> dict:
    child = CHILD.format(here=str(Path(__file__).resolve().parent))
    result = subprocess.run([sys.executable, "-c", child, str(folder), str(permutations),
                             str(threads), "1" if figures else "0", clock],
                            check=True, capture_output=True, text=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=["6x80", "6x800", "1000x80"])
    parser.add_argument("--permutations", type=int, default=1000)
    parser.add_argument("--figures", action="store_true", help="time the first case's figures")
    parser.add_argument("--keep", type=Path,
                        help="write the studies here and keep them; a study already there is "
                             "used again (writing 1000x80 takes minutes)")
    parser.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                        help="time the stages in wall time (default) or CPU time of the process")
    add_options(parser, repeats=1)
    args = parser.parse_args()
    with blas_threads(args.threads):
        print(blas_configuration())
    print(machine_load())
    cases = [tuple(int(x) for x in case.split("x")) for case in args.cases]
    results: dict[tuple, list[dict]] = {case: [] for case in cases}
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        for observers, walkers in cases:
            folder = root / f"{observers}x{walkers}"
            if (folder / "complete").exists():
                print(f"(study {observers}x3x{walkers}: {folder}, written before)")
                continue
            start = time.perf_counter()
            make_study(folder, observers, walkers)
            (folder / "complete").touch()
            print(f"(study {observers}x3x{walkers} written in {time.perf_counter() - start:.0f} s)",
                  flush=True)
        for repeat in range(args.repeats):
            for i, case in enumerate(cases):
                folder = root / f"{case[0]}x{case[1]}"
                results[case].append(run_case(folder, args.permutations, args.threads,
                                              args.figures and i == 0 and repeat == 0,
                                              args.clock))
    totals = {}
    for (observers, walkers), runs in results.items():
        stages = {name: statistics.median(r["timings"][name] for r in runs if name in r["timings"])
                  for name in runs[0]["timings"]}
        totals[(observers, walkers)] = stages["total (no figures)"]
        print(f"\n{observers} observers x 3 sessions x {walkers} walkers: {runs[0]['ratings']} "
              f"ratings, {args.permutations} permutations, median of {len(runs)} run(s), "
              f"{'CPU' if args.clock == 'cpu' else 'wall'} time per stage, "
              f"peak {max(r['peak_mib'] for r in runs):.0f} MiB")
        for name, seconds in stages.items():
            print(f"  {name:<24} {seconds:8.3f} s")
        if len(runs) > 1:
            each = [r["timings"]["total (no figures)"] for r in runs]
            print(f"  each run's total: {', '.join(f'{x:.3f}' for x in each)} s; the slowest is "
                  f"{max(each) / min(each):.2f}x the fastest")
    first = cases[0]
    for case in cases[1:]:
        ratios = [b["timings"]["total (no figures)"] / a["timings"]["total (no figures)"]
                  for a, b in zip(results[first], results[case])]
        print(f"\n{case[0]}x{case[1]} takes {totals[case] / totals[first]:.1f} x the time of "
              f"{first[0]}x{first[1]} (per round: {', '.join(f'{r:.1f}' for r in ratios)})")
    print(machine_load())


if __name__ == "__main__":
    main()
