#!/usr/bin/env python3
"""The pecks a search took, against the prediction's model of a peck.

    python3 scripts/honesty.py tasks/stack.task 100 --keep DIR
    python3 scripts/peck_cost.py DIR [--settle 0.1]

For every pecked insertion in the traces `honesty.py --keep` left in DIR,
the model cost of the pecks it took up to the one that went in (the
prediction's, `src/exec/insert/plan.rs`: each peck after the first lifts
0.5 mm and steps as minimum-jerk moves, 1.875 × distance at the approach's
5 mm/s, presses 0.5 mm down, rests five times for the cell's
`robot.settle_s`, and the peck that goes in presses 2 mm further), against
the search time the trace measured; grouped by the peck that caught, and
over all pecked searches. A search caught at the first contact takes no
search time and is counted apart. Standard library only.
"""

import argparse
import glob
import json
import math
import os

LIFT = 0.5e-3
SPEED = 5e-3
FURTHER = 2e-3


def peck_cost(step, settle):
    """One peck after the first, its lateral step `step` (m) from the last."""
    return (1.875 * (LIFT + step) + LIFT) / SPEED + 5.0 * settle


def model_cost(points, taken, settle):
    """The model's time for the pecks up to `points[taken]`, the one that went in."""
    steps = zip(points[:taken], points[1 : taken + 1])
    return sum(peck_cost(math.hypot(b[0] - a[0], b[1] - a[1]), settle) for a, b in steps) + FURTHER / SPEED


def pecked(trace, settle):
    """A trace's pecked insertions: `(taken, took, model)` for each that went
    in at a later peck, `None` for each that went in at the first contact."""
    rows = []
    for step in trace["steps"]:
        d = step.get("details") or {}
        if d.get("kind") != "insert" or not d.get("pecks") or d.get("search_time_s") is None:
            continue
        found = d.get("found_at_offset_m")
        if found is None:
            rows.append(None)
            continue
        points = d["pecks"]["points_m"]
        taken = points.index(found)
        rows.append((taken, d["search_time_s"], model_cost(points, taken, settle)))
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder")
    parser.add_argument("--settle", type=float, default=0.1)
    args = parser.parse_args()
    by_peck = {}
    first = 0
    for path in sorted(glob.glob(os.path.join(args.folder, "*.json"))):
        with open(path) as f:
            trace = json.load(f)
        for row in pecked(trace, args.settle):
            if row is None:
                first += 1
            else:
                by_peck.setdefault(row[0], []).append(row[1:])
    print(f"in at the first contact: {first}")
    every = []
    for taken in sorted(by_peck):
        rows = by_peck[taken]
        every += rows
        took = sum(r[0] for r in rows) / len(rows)
        model = sum(r[1] for r in rows) / len(rows)
        print(f"peck {taken + 1}: n={len(rows):3}  took {took:6.3f} s  model {model:6.3f} s  {took / model:5.3f}x")
    if every:
        took = sum(r[0] for r in every) / len(every)
        model = sum(r[1] for r in every) / len(every)
        print(f"pecked:  n={len(every):3}  took {took:6.3f} s  model {model:6.3f} s  {took / model:5.3f}x")


if __name__ == "__main__":
    main()
