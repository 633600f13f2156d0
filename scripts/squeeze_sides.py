#!/usr/bin/env python3
"""Where the sim's squeeze leaves a held part, by the side it stood on.

    python3 scripts/squeeze_sides.py DIR [DIR ...]

Reads the traces `honesty.py --keep DIR` left (one JSON trace per seed)
and, for every step that leaves a part held with the sim's truth (a grasp,
or a place's regrasp), prints the truth's error against the belief's mean
in the gripper frame: the lean about the gripper's y (mrad, the left
perturbation's y: the tilt towards a pad), the offset across the jaws
(the gripper's x, µm) and the turn about the gripper's z (mrad), each as
mean ± sd. A grasp's rows are split by the side of the jaws' centre the
part stood on before the squeeze: the part's truth in the record of the
step before, in the frame of the grasp's pose (`details.grasp`), along
the gripper's x. A place's regrasp has no such split (the part stands
where the hand let it go). The figures in the doc of the cell's
`gripper.squeeze_lean_sigma_rad` come from this. Standard library only.
"""

import glob
import json
import math
import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from honesty import rotation, rotation_log  # noqa: E402


def gripper_errors(record):
    """(lean about y, across along x, turn about z) of the truth against
    the mean of a gripper-frame record: rad, m, rad."""
    r_mean = rotation(record["mean"]["quat_wxyz"])
    r_truth = rotation(record["truth"]["quat_wxyz"])
    left = [[sum(r_truth[i][k] * r_mean[j][k] for k in range(3)) for j in range(3)] for i in range(3)]
    turn = rotation_log(left)
    across = record["truth"]["xyz_m"][0] - record["mean"]["xyz_m"][0]
    return turn[1], across, turn[2]


def side_before(before, grasp):
    """-1 or +1: the side of the gripper's x the part's truth stood on
    before the squeeze, in the frame of the grasp's pose."""
    r = rotation(grasp["quat_wxyz"])
    d = [t - g for t, g in zip(before["truth"]["xyz_m"], grasp["xyz_m"])]
    x = sum(r[k][0] * d[k] for k in range(3))
    return -1 if x < 0 else 1


def spread(values, scale):
    if len(values) < 2:
        return f"{values[0] * scale:+7.2f}        " if values else "       —       "
    return f"{statistics.mean(values) * scale:+7.2f} ± {statistics.stdev(values) * scale:5.2f}"


def held_rows(trace, name):
    """((task, step, part, side), (lean, across, turn)) for every part a
    step of `trace` leaves held with a truth: a grasp's split by the side
    the part stood on before it, a place's regrasp as `regrasp`."""
    previous = {}
    for step in trace["steps"]:
        for part, record in step["parts"].items():
            held = record.get("frame") == "gripper" and record.get("truth")
            before = previous.get(part)
            grasp = step.get("details", {}).get("grasp")
            if held and step["verb"] == "grasp" and grasp and before and before.get("truth"):
                side = "−x" if side_before(before, grasp) < 0 else "+x"
            elif held and step["verb"] == "place":
                side = "regrasp"
            else:
                side = None
            if side:
                label = f"{step['index']} {step.get('label') or step['verb']}"
                yield (name, label, part, side), gripper_errors(record)
            previous[part] = record


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    table = {}
    for folder in sys.argv[1:]:
        name = os.path.basename(os.path.normpath(folder))
        for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
            try:
                with open(path, encoding="utf-8") as f:
                    trace = json.load(f)
            except (OSError, ValueError):
                print(f"skipped {path}: not a trace", file=sys.stderr)
                continue
            for key, errors in held_rows(trace, name):
                table.setdefault(key, []).append(errors)
    if not table:
        sys.exit("no held part with a truth in these traces")
    print(f"{'task':12} {'step':12} {'part':6} {'side':8} {'n':>4}  {'lean about y (mrad)':>19}  {'across x (µm)':>17}  {'turn about z (mrad)':>19}")
    for (task, step, part, side), rows in sorted(table.items()):
        lean, across, turn = ([r[i] for r in rows] for i in range(3))
        rms = math.sqrt(sum(v * v for v in lean) / len(lean))
        print(
            f"{task:12} {step:12} {part:6} {side:8} {len(rows):4}  {spread(lean, 1e3)}  {spread(across, 1e6):>17}  {spread(turn, 1e3)}"
            f"   (lean RMS {rms * 1e3:.2f})"
        )


if __name__ == "__main__":
    main()
