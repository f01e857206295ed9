#!/usr/bin/env python3
"""Slurry's fluid kernel against lbmpy's generated one, side by side (README, "Speed").

Interleaved rounds on the same machine: in each round, for each precision, lbmpy's benchmark
(`../shared/bench/lbmpy_bench.py`, run by the Python that has lbmpy installed: its README says
how) times its kernel on every grid and thread count, then `slurry bench` times Slurry's on the
same ones. The table gives the median over the rounds of each side's median, their ratio, and
Slurry's fraction of the streaming ceiling it measures itself (`slurry bench`'s
`fraction_of_ceiling`: a pass that only reads and writes the lattice's bytes once).

    python3 docs/peer.py --rounds 3                      # in place: Slurry BGK vs lbmpy srt-aa
    python3 docs/peer.py --streaming pull --variant srt-pull
    python3 docs/peer.py --collision mrt --precisions f64

Standard library only; run from the repository root with nothing else running (the machine is
shared: single rounds move by 10-30 %).
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys


def lbmpy_round(args, precision):
    cmd = [
        args.lbmpy_python, args.peer, "--grids", args.grids, "--variants", args.variant,
        "--precisions", precision, "--threads", args.threads, "--reps", str(args.reps),
    ]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    rates = {}
    for line in out.splitlines():
        m = re.search(r"^LBM .*grid=(\d+)x(\d+) threads=(\d+) .*median_mlups=([0-9.]+)", line)
        if m:
            rates[(int(m[1]), int(m[2]), int(m[3]))] = float(m[4])
    return rates


def slurry_one(args, precision, nx, ny, threads):
    # About 0.2 s a repetition at 300 MLUPS, at least 50 steps.
    steps = max(50, int(0.2 * 300e6 / (nx * ny)))
    cmd = [
        args.slurry, "bench", "--nx", str(nx), "--ny", str(ny), "--threads", str(threads),
        "--collision", args.collision, "--streaming", args.streaming, "--precision", precision,
        "--steps", str(steps), "--repeat", str(args.reps), "--json",
    ]
    d = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    return d["mlups_median"], d.get("fraction_of_ceiling"), d.get("ceiling_mlups")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slurry", default="target/release/slurry")
    ap.add_argument("--lbmpy-python", default=os.path.expanduser("~/lbmpy-venv/bin/python"))
    ap.add_argument("--peer", default="../shared/bench/lbmpy_bench.py")
    ap.add_argument("--grids", default="200x600,800x100,1024x1024,4096x4096")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--precisions", default="f64,f32")
    ap.add_argument("--variant", default="srt-aa", help="lbmpy's kernel (srt-aa, srt-pull, ...)")
    ap.add_argument("--collision", default="bgk", help="Slurry's collision model")
    ap.add_argument("--streaming", default="in-place", help="Slurry's streaming pattern")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    grids = [tuple(int(v) for v in g.split("x")) for g in args.grids.split(",")]
    threads = [int(t) for t in args.threads.split(",")]
    peer, ours, frac, ceil = {}, {}, {}, {}
    for r in range(args.rounds):
        for p in args.precisions.split(","):
            for key, v in lbmpy_round(args, p).items():
                peer.setdefault((p,) + key, []).append(v)
            for nx, ny in grids:
                for t in threads:
                    m, f, c = slurry_one(args, p, nx, ny, t)
                    ours.setdefault((p, nx, ny, t), []).append(m)
                    frac.setdefault((p, nx, ny, t), []).append(f or float("nan"))
                    ceil.setdefault((p, nx, ny, t), []).append(c or float("nan"))
        print(f"round {r + 1} of {args.rounds} done", file=sys.stderr, flush=True)
    med = statistics.median
    print(f"Slurry {args.collision} {args.streaming} against lbmpy {args.variant}, "
          f"medians of {args.rounds} interleaved rounds (MLUPS)")
    print("| grid | float | threads | Slurry | lbmpy | ratio | Slurry / ceiling | ceiling |")
    print("|---|---|---|---|---|---|---|---|")
    for key in sorted(ours, key=lambda k: (k[0], k[1] * k[2], k[3])):
        p, nx, ny, t = key
        o = med(ours[key])
        q = med(peer[key]) if key in peer else float("nan")
        print(f"| {nx} × {ny} | {p} | {t} | {o:.0f} | {q:.0f} | {o / q:.2f} | "
              f"{100 * med(frac[key]):.0f} % | {med(ceil[key]):.0f} |")


if __name__ == "__main__":
    main()
