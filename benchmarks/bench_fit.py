"""Time to linearise N walkers (10 gait cycles at 120 Hz), against curve_fit and the first version.

1. ``fit_walkers`` on N = 80, 800 and 8,000 random walkers with 1 mm marker noise: the time per
   walker and the growth with N (linear is 10× the time for 10× the walkers). The walkers are made
   64 at a time and only the fitting is timed (8,000 walkers would need 3.5 GB at once).
2. On the same 40 walkers, in interleaved runs: ``fit_walkers``, the first version's fit (a
   bounded Brent search per walker, kept in ``tests/linear_reference.py``), and
   ``scipy.optimize.curve_fit`` one coordinate at a time (six parameters per coordinate, ω
   included, started from the true frequency). Printed as ratios of medians from this run.

Times are given twice: wall time, and the CPU time of the process (``time.process_time``). With one
BLAS thread the fit runs on one core, so its CPU time is the time it takes on one core of its own;
on a machine shared with other work, wall time also counts the time the process waited for a core.
The load average is printed with the figures.

Run: ``.venv/bin/python benchmarks/bench_fit.py [--sizes 80 800 8000] [--threads 1] [--repeats 3]
[--rounds 1]``
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from common import add_options, blas_configuration, blas_threads, interleaved, machine_load
from scipy.optimize import curve_fit

from stimuli.linear import fit_walkers
from stimuli.testing import make_recording, random_coefficients

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from linear_reference import reference_coefficients, reference_frequency  # noqa: E402

BATCH = 64


def walkers(n: int, seed: int = 0):
    """Yield n random walkers of 10 cycles at 120 Hz with 1 mm noise, with their frequencies."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        frequency = rng.uniform(0.8, 1.1)
        yield frequency, make_recording(random_coefficients(rng), frequency, 10,
                                        start_phase=rng.uniform(0, 2 * math.pi), noise_mm=1.0,
                                        rng=rng, walker_id=f"w{i}")


def time_fits(n: int) -> tuple[float, float]:
    """Wall and CPU seconds spent in fit_walkers over n walkers, fitted BATCH at a time as they are
    made."""
    wall, cpu, batch = 0.0, 0.0, []
    for _, walker in walkers(n):
        batch.append(walker)
        if len(batch) == BATCH or walker.walker_id == f"w{n - 1}":
            start, start_cpu = time.perf_counter(), time.process_time()
            fit_walkers(batch, chunk_size=BATCH)
            wall += time.perf_counter() - start
            cpu += time.process_time() - start_cpu
            batch = []
    return wall, cpu


def _model(t, a0, a1, a2, a3, a4, omega):
    return (a0 + a1 * np.sin(omega * t) + a2 * np.cos(omega * t) + a3 * np.sin(2 * omega * t)
            + a4 * np.cos(2 * omega * t))


def curve_fit_all(items) -> None:
    for frequency, walker in items:
        values = walker.positions.reshape(walker.n_frames, -1)
        for column in values.T:
            curve_fit(_model, walker.time_s, column,
                      p0=[column.mean(), 0, 0, 0, 0, 2 * math.pi * frequency])


def first_version(items) -> None:
    for _, walker in items:
        frequency = reference_frequency(walker.time_s, walker.positions)
        reference_coefficients(walker.time_s, walker.positions, frequency)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[80, 800, 8000])
    parser.add_argument("--compare-walkers", type=int, default=40)
    parser.add_argument("--rounds", type=int, default=1,
                        help="measure the ratios this many times, to see how much they vary")
    add_options(parser)
    args = parser.parse_args()

    with blas_threads(args.threads):
        print(blas_configuration())
        print(machine_load())
        print(f"\nfit_walkers ({args.repeats} runs for N < 8000, median)")
        print(f"{'N':>6}  {'wall s':>8}  {'walkers/s':>9}  {'CPU s':>8}  {'CPU ms/walker':>13}  "
              f"{'walkers/s on one core':>21}  {'x CPU time of previous N':>26}")
        previous = None
        for n in args.sizes:
            runs = args.repeats if n < 8000 else 1
            timings = [time_fits(n) for _ in range(runs)]
            wall = float(np.median([w for w, _ in timings]))
            cpu = float(np.median([c for _, c in timings]))
            growth = f"{cpu / previous[1]:.1f} for {n / previous[0]:.0f}x N" if previous else ""
            print(f"{n:6d}  {wall:8.3f}  {n / wall:9.0f}  {cpu:8.3f}  {1000 * cpu / n:13.3f}  "
                  f"{n / cpu:21.0f}  {growth:>26}", flush=True)
            previous = (n, cpu)

        m = args.compare_walkers
        items = list(walkers(m, seed=1))
        batch = [w for _, w in items]
        fit_walkers(batch)  # warm
        tasks = {"fit_walkers": lambda: fit_walkers(batch),
                 "first version": lambda: first_version(items),
                 "curve_fit": lambda: curve_fit_all(items)}
        ratios: dict[str, list[float]] = {}
        for round_ in range(args.rounds):
            for label, clock in (("CPU", time.process_time), ("wall", time.perf_counter)):
                medians = interleaved(tasks, args.repeats, clock=clock)
                ours = medians["fit_walkers"] / m
                print(f"\nthe same {m} walkers, {label} time, median of {args.repeats} "
                      f"interleaved runs{f' (round {round_ + 1})' if args.rounds > 1 else ''}:")
                for name, seconds in medians.items():
                    print(f"  {name:<14} {1000 * seconds / m:8.3f} ms/walker   "
                          f"{seconds / m / ours:6.1f}x the time of fit_walkers")
                    ratios.setdefault(f"{name} / fit_walkers, {label}", []).append(
                        seconds / m / ours)
        if args.rounds > 1:
            print(f"\nthe ratios over {args.rounds} rounds (largest / smallest):")
            for name, values in ratios.items():
                if not name.startswith("fit_walkers"):
                    print(f"  {name:<30} {', '.join(f'{v:.1f}' for v in values)}   "
                          f"{max(values) / min(values):.2f}")
        print("(curve_fit estimates one ω per coordinate, 45 per walker; the others one per "
              "walker)")
        print(machine_load())

if __name__ == "__main__":
    main()
