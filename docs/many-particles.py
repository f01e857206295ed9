#!/usr/bin/env python3
"""Per-step cost of a scene against its disk count: the many-particle table of the README.

A closed square box, h = 0.1 mm, water-like fluid (nu = 1e-5 m2/s, TRT, tau = 0.8), N disks of
D = 1 mm (D/h = 10, 1500 kg/m3) on a staggered grid in the upper part, gravity on, 200 steps
(0.02 s), `output.every` 100, run with `slurry run SCENE --quiet --no-record --summary S`; the
per-step time of each stage from the summary's `stage_times`. 400 x 400 cells up to 400 disks,
800 x 800 for 1000, 2000 x 2000 and D/h = 8 for 10 000 (`--large`).

    python3 docs/many-particles.py [--slurry target/release/slurry] [--rounds 3] [--large]

Prints one row a scene and coupling: the median over the rounds of the whole step and of
each stage [ms], and the step's ratio to the same box without disks.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile


def scene(n, method, cells=400, d_over_h=10.0, steps=200):
    h = 1e-4
    width = cells * h
    d = d_over_h * h
    pitch = 1.9 * d
    disks = []
    if n:
        columns = max(1, int((width - 2 * d) / pitch))
        rows = math.ceil(n / columns)
        for j in range(rows):
            for i in range(columns):
                if len(disks) == n:
                    break
                x = d + pitch * (i + 0.5) + (0.25 * d if j % 2 else 0.0)
                y = width - d - pitch * (j + 0.5)
                disks.append(
                    {"type": "disk", "position": [x, y], "radius": d / 2, "density": 1500.0}
                )
    walls = {side: {"type": "wall"} for side in ("left", "right", "bottom", "top")}
    return {
        "version": 1,
        "name": f"many-{n}-{method}",
        "domain": {"width": width, "height": width, "spacing": h, "boundaries": walls},
        "fluid": {
            "density": 1000.0,
            "viscosity": 1e-5,
            "collision": "trt",
            "expected_peak_velocity": 0.05,
        },
        "time": {"tau": 0.8, "duration": steps * 1e-4},
        "particles": disks,
        "coupling": {"method": method},
        "contact": {"stiffness": 1.2e5, "restitution": 0.5, "friction": 0.3},
        "gravity": [0.0, -9.81],
        "output": {"every": 100},
        "monitor": {"every": 100},
    }


def run(slurry, sc, workdir):
    path = os.path.join(workdir, sc["name"] + ".json")
    summary = os.path.join(workdir, sc["name"] + ".summary.json")
    with open(path, "w") as f:
        json.dump(sc, f)
    cmd = [slurry, "run", path, "--quiet", "--no-record", "--summary", summary]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{sc['name']} failed: {done.stderr.strip()[-400:]}")
    with open(summary) as f:
        s = json.load(f)
    steps = s["steps"]
    stages = {k: 1e3 * v / steps for k, v in s["stage_times"].items()}
    return 1e3 * s["wall_time"] / steps, stages


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slurry", default="target/release/slurry")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--large", action="store_true", help="also the 10 000-disk box")
    args = ap.parse_args()
    cases = [(n, m, 400, 10.0) for n in (0, 1, 10, 100, 400) for m in ("imb", "ibm") if n or m == "imb"]
    cases += [(0, "imb", 800, 10.0), (1000, "imb", 800, 10.0), (1000, "ibm", 800, 10.0)]
    if args.large:
        cases += [(0, "imb", 2000, 8.0), (10000, "imb", 2000, 8.0), (10000, "ibm", 2000, 8.0)]
    results = {c: [] for c in cases}
    with tempfile.TemporaryDirectory() as work:
        # Interleaved rounds: every case once a round.
        for _ in range(args.rounds):
            for c in cases:
                results[c].append(run(args.slurry, scene(c[0], c[1], c[2], c[3]), work))
    bare = {}
    print("| box | disks | coupling | ms/step | x no disks | largest stages (ms/step) |")
    print("|---|---|---|---|---|---|")
    for c in cases:
        n, method, cells, _ = c
        step = statistics.median(r[0] for r in results[c])
        names = results[c][0][1].keys()
        stages = {k: statistics.median(r[1][k] for r in results[c]) for k in names}
        if n == 0:
            bare[cells] = step
        ratio = step / bare[cells] if cells in bare else float("nan")
        top = sorted(stages.items(), key=lambda kv: -kv[1])[:4]
        parts = ", ".join(f"{k} {v:.3f}" for k, v in top if v >= 0.005)
        label = "–" if n == 0 else method.upper()
        print(f"| {cells} x {cells} | {n} | {label} | {step:.3f} | {ratio:.2f} | {parts} |")


if __name__ == "__main__":
    main()
