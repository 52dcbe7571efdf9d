"""Extract the joint-angle time courses of the CMU walks into stimuli/cmu_gait.json.

Run once (the JSON file is committed): ``.venv/bin/python scripts/extract_cmu_gait.py --cmu CMU_DIR
[--out stimuli/cmu_gait.json]``, with CMU_DIR a folder holding ``bvh/*.bvh`` and
``asf_amc/*.asf, *.amc`` from the CMU database.

Every walk in ``bvh/`` and ``asf_amc/`` is imported (stimuli.importers: walking in place along +y,
whole gait cycles; walks that are refused are listed and left out), linearised
(stimuli.linear.fit_walker gives the gait frequency and the phase reference: θ = 0 when the right
ankle is furthest in front), and turned into the angle series of stimuli.gaitmodel. Each series is
stored as the coefficients of a Fourier series in θ with 6 harmonics, with the SD of what those
leave (the walk's cycle-to-cycle variation). Each walk is also stored mirrored (left and right
swapped, x negated): a mirrored walk is as real as the walk, and the population then has no
left-right bias of its own.

The data: CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu ("The data used in this project
was obtained from mocap.cs.cmu.edu. The database was created with funding from NSF EIA-0196217.").
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from stimuli.gaitmodel import SERIES, fit_harmonics, series_from_positions, unwrap_angles
from stimuli.importers import MocapImportError, import_walk
from stimuli.importers.units import leg_length
from stimuli.linear import fit_walker
from stimuli.skeleton import JOINTS
from stimuli.walkerset import Walker

N_HARMONICS = 6
MIRROR = [JOINTS.index(j.replace("r_", "#").replace("l_", "r_").replace("#", "l_")) for j in JOINTS]


def entry(walker: Walker, trial: str, subject: str, mirrored: bool) -> dict:
    fitted = fit_walker(walker)
    phase = 2 * math.pi * fitted.frequency_hz * walker.time_s + fitted.start_phase_rad
    leg = leg_length(walker.positions)
    series = unwrap_angles(series_from_positions(walker.positions, leg))
    coefficients, residual_sd = fit_harmonics(phase, series, N_HARMONICS)
    return {"trial": trial + ("m" if mirrored else ""), "subject": subject, "mirrored": mirrored,
            "frequency_hz": round(fitted.frequency_hz, 5), "n_cycles": round(fitted.n_cycles, 3),
            "leg_mm": round(leg, 2), "residual_power": round(fitted.residual_power, 5),
            "coefficients": np.round(coefficients, 6).tolist(),
            "residual_sd": np.round(residual_sd, 6).tolist()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cmu", required=True, metavar="CMU_DIR",
                        help="folder with bvh/ and asf_amc/ walks of the CMU database")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "stimuli"
                                             / "cmu_gait.json"))
    args = parser.parse_args()
    cmu = Path(args.cmu)
    files = [("bvh", f) for f in sorted((cmu / "bvh").glob("*.bvh"))]
    files += [("amc", f) for f in sorted((cmu / "asf_amc").glob("*.amc"))]
    if not files:
        parser.error(f"--cmu {cmu}: no walks there (expected bvh/*.bvh or asf_amc/*.amc)")
    trials, left_out = [], []
    for fmt, path in files:
        try:
            walker, _ = import_walk(fmt, path)
        except MocapImportError as err:
            # the reason without the folder it was read from (the JSON is committed and shipped)
            left_out.append(f"{path.name}: {str(err).removeprefix(f'{path}: ')}")
            continue
        subject = path.stem.split("_")[0]
        trials.append(entry(walker, path.stem, subject, False))
        mirrored = walker.positions[:, MIRROR] * np.array([-1.0, 1.0, 1.0])
        trials.append(entry(Walker(walker.walker_id, walker.time_s, mirrored), path.stem, subject,
                            True))
        print(f"{path.name}: {walker.n_frames} frames, {trials[-2]['frequency_hz']:.3f} Hz")
    document = {
        "format": "eigenwalkers-cmu-gait", "version": 1,
        "source": "CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu. The database was "
                  "created with funding from NSF EIA-0196217.",
        "made_by": "scripts/extract_cmu_gait.py", "n_harmonics": N_HARMONICS,
        "series": list(SERIES), "units": "pelvis_x/y/z in leg lengths, the rest in radians",
        "left_out": left_out, "trials": trials,
    }
    Path(args.out).write_text(json.dumps(document, separators=(",", ":")) + "\n", encoding="utf-8")
    print(f"wrote {len(trials)} series ({len(trials) // 2} walks, mirrored too) to {args.out}; "
          f"left out {len(left_out)}:")
    for line in left_out:
        print("  " + line)


if __name__ == "__main__":
    main()
