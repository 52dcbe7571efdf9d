"""Residual power of the second-order Fourier fit on every CMU walk, after import.

Imports every walk in ``bvh/`` and ``asf_amc/`` of the CMU folder with the default settings
(python -m stimuli import), linearises it (stimuli.linear.fit_walker) and prints one row a walk.
A walk the importer refuses is imported again with ``--min-cycles 1`` (and the refusal shown), so
that every walk has a figure.

Run: ``.venv/bin/python scripts/cmu_residuals.py --cmu CMU_DIR``, with CMU_DIR a folder holding
``bvh/*.bvh`` and ``asf_amc/*.asf``/``*.amc`` walks of the CMU Graphics Lab Motion Capture Database
(your own copy; see its terms of use).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from stimuli.importers import MocapImportError, import_walk


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cmu", required=True, metavar="CMU_DIR",
                        help="folder with bvh/ and asf_amc/ walks of the CMU database")
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    cmu = Path(args.cmu)
    files = [("bvh", f) for f in sorted((cmu / "bvh").glob("*.bvh"))]
    files += [("amc", f) for f in sorted((cmu / "asf_amc").glob("*.amc"))]
    if not files:
        parser.error(f"--cmu {cmu}: no walks there (expected bvh/*.bvh or asf_amc/*.amc)")
    print("| walk | format | frames in | frames kept | cycles | gait Hz | speed m/s | turn ° "
          "| residual power | note |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    kept = []
    for fmt, path in files:
        note = ""
        try:
            walker, report = import_walk(fmt, path)
        except MocapImportError as err:
            reason = str(err).split(": ", 1)[1].rstrip(".")
            note = f"refused by default ({reason}); shown with --min-cycles 1"
            try:
                walker, report = import_walk(fmt, path, min_cycles=1)
            except MocapImportError as again:
                print(f"| {path.stem} | {fmt} | | | | | | | | refused: {again} |")
                continue
        residual = report.residual_power  # fit_walker's, on the walker as written
        if not note:
            kept.append(residual)
        print(f"| {path.stem} | {fmt} | {report.frames_in} | {report.frames} | {report.n_cycles:.2f} "
              f"| {report.frequency_hz:.3f} | {report.speed_m_s:.2f} "
              f"| {report.heading_change_deg:.0f} | {100 * residual:.2f}% | {note} |")
    values = np.array(kept)
    print(f"\n{len(values)} walks imported with the defaults: residual power median "
          f"{100 * np.median(values):.2f}%, range {100 * values.min():.2f}% to "
          f"{100 * values.max():.2f}%")


if __name__ == "__main__":
    main()
