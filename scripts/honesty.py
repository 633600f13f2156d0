#!/usr/bin/env python3
"""Honesty of a task's beliefs over seeded runs, against the sim's truth.

    python3 scripts/honesty.py tasks/single_pin.task 200 [--cell CELL.toml] [--bin PATH]
                               [--axes] [--first S] [--keep DIR | --from DIR]

Runs `sigmatask run TASK --seed S --json` for seeds 0..N-1 (or S..S+N-1
with `--first S`; two at a time)
(`--keep DIR` leaves the traces in DIR; `--from DIR` reads the traces a
run with `--keep` left there instead of running) and prints, per step and part, the mean NEES of the truth under the belief
with its degrees of freedom, the share inside the 95 % region and the worst run
(its seed, and the mean of the others: one slipped grip can carry a mean); for each
insertion the offset belief's NEES (2 dof), the second pin's misalignment
across the line of the pins (1 dof, the turn ψ as an offset), the search
time, the predicted time and the lower bound; for each relative belief an
expectation asks about (`expect A relative to B`), its NEES (6 dof). With
`--axes`, also per step and part the mean (error / σ)² along each of the
part's own axes (x y z rx ry rz: the error and the covariance's diagonal
in the mean's frame, as the trace's `cov_*_part_frame`), which says which
axis a NEES off its degrees of freedom comes from, and per relative belief
the same along the reference's axes (the record's σ are on them, its
rotation perturbations left-multiplied). Standard library only;
the binary defaults to target/release/sigmatask (`cargo build --release`).
"""

import argparse
import concurrent.futures
import glob
import json
import math
import os
import subprocess
import sys
import tempfile

# χ² quantiles at 95 %.
Q95 = {1: 3.841, 2: 5.991, 3: 7.815, 6: 12.592}


def run(binary, task, seed, cell, folder):
    out = os.path.join(folder, f"{seed}.json")
    command = [binary, "run", task, "--seed", str(seed), "--json", out]
    if cell:
        command += ["--cell", cell]
    subprocess.run(command, capture_output=True, check=False)
    try:
        with open(out, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def rotation(q):
    """The rotation matrix of a unit quaternion (w, x, y, z), as rows."""
    w, x, y, z = q
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def transposed_times(a, b):
    """aᵀ b for 3 × 3 matrices as rows."""
    return [[sum(a[k][i] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def rotation_log(r):
    """The rotation vector of a rotation matrix (its axis times its angle)."""
    c = max(-1.0, min(1.0, (r[0][0] + r[1][1] + r[2][2] - 1) / 2))
    angle = math.acos(c)
    v = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]]
    if angle < 1e-9:
        return [e / 2 for e in v]
    if math.pi - angle < 1e-6:
        # Near a half turn the skew part vanishes: the axis from the diagonal.
        axis = [math.sqrt(max(0.0, (r[i][i] + 1) / 2)) for i in range(3)]
        k = max(range(3), key=lambda i: axis[i])
        for i in range(3):
            if i != k and r[k][i] + r[i][k] < 0:
                axis[i] = -axis[i]
        # The skew part, 2 sin(angle) × the axis, still gives its sign.
        if sum(a * e for a, e in zip(axis, v)) < 0:
            axis = [-a for a in axis]
        return [angle * e for e in axis]
    return [e * angle / (2 * math.sin(angle)) for e in v]


def pose_error(record, frame):
    """The truth's error against the mean of a trace record (x y z rx ry
    rz): in the mean's frame (`frame="mean"`, the right perturbation, as a
    part record's `cov_*_part_frame`) or in the frame the poses are written
    in (`frame="outer"`, the left perturbation, as a relative record's σ);
    `None` without a truth."""
    truth, mean = record.get("truth"), record.get("mean")
    if not truth or not mean:
        return None
    r_mean = rotation(mean["quat_wxyz"])
    r_truth = rotation(truth["quat_wxyz"])
    d = [t - m for t, m in zip(truth["xyz_m"], mean["xyz_m"])]
    if frame == "mean":
        trans = [sum(r_mean[k][i] * d[k] for k in range(3)) for i in range(3)]
        return trans + rotation_log(transposed_times(r_mean, r_truth))
    # (R_truth R_meanᵀ)[i][j] = Σ_k R_truth[i][k] R_mean[j][k].
    left = [[sum(r_truth[i][k] * r_mean[j][k] for k in range(3)) for j in range(3)] for i in range(3)]
    return d + rotation_log(left)


def over(errors, variances):
    """(error / σ)² per axis; an axis held exact (σ = 0) reads 0."""
    return [(e * e / v if v > 0 else 0.0) for e, v in zip(errors, variances)]


def axis_z2(record):
    """(error / σ)² along the part's x y z rx ry rz for one part record of
    a trace (the truth against the mean, in the mean's frame, over the
    diagonal of `cov_trans_part_frame` and `cov_rot_part_frame`); `None`
    without a truth. An axis the belief holds exact (σ = 0) reads 0."""
    errors = pose_error(record, "mean")
    if errors is None:
        return None
    variances = [record["cov_trans_part_frame"][i][i] for i in range(3)] + [
        record["cov_rot_part_frame"][i][i] for i in range(3)
    ]
    return over(errors, variances)


def relative_axis_z2(record):
    """(error / σ)² along x y z rx ry rz of the reference part's frame for
    one relative record of a trace (`A` in `B`'s frame: the translation's
    error in `B`'s coordinates, the rotation's as the left perturbation
    log(R_truth R_meanᵀ), over the record's σ); `None` without a truth.
    An axis held exact (σ = 0) reads 0."""
    errors = pose_error(record, "outer")
    if errors is None:
        return None
    s = record["sigma"]
    sigmas = [s["x_m"], s["y_m"], s["z_m"], s["rx_rad"], s["ry_rad"], s["rz_rad"]]
    return over(errors, [v * v for v in sigmas])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task")
    parser.add_argument("runs", type=int)
    parser.add_argument("--cell")
    parser.add_argument("--bin", default="target/release/sigmatask")
    parser.add_argument("--axes", action="store_true", help="per-axis (error / σ)² in the part's frame")
    parser.add_argument("--first", type=int, default=0, metavar="S", help="the first seed (default 0)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--keep", metavar="DIR", help="leave the traces in DIR")
    where.add_argument("--from", dest="source", metavar="DIR", help="read DIR's traces instead of running")
    args = parser.parse_args()
    if args.source:
        traces = []
        for path in sorted(glob.glob(os.path.join(args.source, "*.json"))):
            try:
                with open(path, encoding="utf-8") as f:
                    traces.append(json.load(f))
            except (OSError, ValueError):
                print(f"skipped {path}: not a trace", file=sys.stderr)
        traces = traces[: args.runs]
    else:
        if args.keep:
            os.makedirs(args.keep, exist_ok=True)
        with tempfile.TemporaryDirectory() as scratch:
            folder = args.keep or scratch
            with concurrent.futures.ThreadPoolExecutor(2) as pool:
                traces = list(
                    pool.map(
                        lambda s: run(args.bin, args.task, s, args.cell, folder),
                        range(args.first, args.first + args.runs),
                    )
                )
    traces = [t for t in traces if t]
    if not traces:
        sys.exit("no trace was written: is the binary built?")
    outcomes = {}
    for t in traces:
        outcomes[json.dumps(t["outcome"])] = outcomes.get(json.dumps(t["outcome"]), 0) + 1
    print(f"{args.task}: {len(traces)} runs, outcomes {outcomes}")
    nees = {}
    figures = {}
    axes = {}
    relative_axes = {}
    for t in traces:
        seed = t.get("seed")
        for step in t["steps"]:
            key = f"{step['index']:2} {step.get('label') or step['verb']}"
            for part, record in step["parts"].items():
                if record.get("nees") is not None:
                    nees.setdefault((key, part, record["nees_dof"]), []).append((record["nees"], seed))
                z2 = axis_z2(record) if args.axes else None
                if z2 is not None:
                    axes.setdefault((key, part), []).append(z2)
            for record in step.get("relative", []):
                name = f"{record['part']} in {record['relative_to']}"
                if record.get("nees") is not None:
                    nees.setdefault((key, name, record["nees_dof"]), []).append((record["nees"], seed))
                z2 = relative_axis_z2(record) if args.axes else None
                if z2 is not None:
                    relative_axes.setdefault((key, name), []).append(z2)
            d = step["details"]
            if d.get("kind") != "insert":
                continue
            if d.get("true_offset_nees") is not None:
                nees.setdefault((key, "offset", 2), []).append((d["true_offset_nees"], seed))
            second = d.get("second_pin") or {}
            if second.get("true_misalignment_m"):
                across = second["true_misalignment_m"][0] - second["misalignment_mean_m"][0]
                nees.setdefault((key, "second pin across", 1), []).append(
                    ((across / second["misalignment_sigma_m"]) ** 2, seed)
                )
            for name in ("search_time_s", "predicted_expected_time_s", "lower_bound_offset_s"):
                if d.get(name) is not None:
                    figures.setdefault((key, name), []).append(d[name])
    for (key, part, dof), pairs in sorted(nees.items()):
        values = [v for v, _ in pairs]
        mean = sum(values) / len(values)
        inside = sum(1 for v in values if v <= Q95[dof]) / len(values)
        worst, worst_seed = max(pairs, key=lambda p: p[0])
        # The mean without the worst run: how much one run moves it.
        rest = (sum(values) - worst) / (len(values) - 1) if len(values) > 1 else mean
        print(
            f"{key:28} {part:18} n={len(values):4}  NEES {mean:6.2f} / {dof}  inside 95 %: {inside * 100:5.1f} %"
            f"  worst {worst:7.1f} (seed {worst_seed}; the rest {rest:.2f})"
        )
    for (key, name), values in sorted(figures.items()):
        print(f"{key:28} {name:28} mean {sum(values) / len(values):.3f} over {len(values)}")
    if axes:
        print("mean (error / σ)² along the part's axes (1 each when honest):")
    print_axes(axes)
    if relative_axes:
        print("mean (error / σ)² of the relative beliefs along the reference's axes:")
    print_axes(relative_axes)


def print_axes(table):
    for (key, part), rows in sorted(table.items()):
        means = [sum(r[i] for r in rows) / len(rows) for i in range(6)]
        cells = "  ".join(f"{a} {m:5.2f}" for a, m in zip(("x", "y", "z", "rx", "ry", "rz"), means))
        print(f"{key:28} {part:18} n={len(rows):4}  {cells}")


if __name__ == "__main__":
    main()
