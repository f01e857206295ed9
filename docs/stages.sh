#!/bin/sh
# Measures what a scene adds on top of its own fluid kernel (README, "What a scene pays for"):
# for the fixed bed and for the same lattice without disks or body force, the best of 30 timed
# 100-step repetitions of `slurry bench --scenario` against the best 100-step window of a
# 3000-step run (`/solver/stats.stage_ms` in its MCAP), interleaved ROUNDS times, with the bare
# periodic kernel beside them. Needs the MCAP reader of tests/interop/requirements.txt (made in
# target/ci-venv if missing). About 3 minutes a round on 2 cores; run from the repository root
# with nothing else running.
set -eu
S=${SLURRY:-target/release/slurry}
ROUNDS=${ROUNDS:-3}
PY=target/ci-venv/bin/python
if [ ! -x "$PY" ]; then
  python3 -m venv target/ci-venv
  target/ci-venv/bin/pip install --quiet --disable-pip-version-check -r tests/interop/requirements.txt
fi
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

kernel() { # label, scenario arguments...
  label=$1; shift
  "$S" bench --scenario "$@" --steps 100 --repeat 30 --json >"$TMP/k.json"
  "$PY" - "$label" "$TMP/k.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[2]))
print(f"{sys.argv[1]:<6} kernel alone       best {d['ms_per_step_best']:.4f} ms  median {d['ms_per_step_median']:.4f} ms")
PY
}

run() { # label, scenario arguments...
  label=$1; shift
  "$S" run "$@" --quiet --out "$TMP/r.mcap" >/dev/null
  "$PY" - "$label" "$TMP/r.mcap" <<'PY'
import json, statistics, sys
from mcap.reader import make_reader
fluid, step = [], []
with open(sys.argv[2], "rb") as f:
    for _, _, m in make_reader(f).iter_messages(topics=["/solver/stats"]):
        d = json.loads(m.data)
        if d["step"] > 0:
            fluid.append(d["stage_ms"]["fluid"])
            step.append(d["step_wall_time_ms"] - d["stage_ms"]["observe"])
# The first window holds the warm-up, the last may be short.
fluid, step = fluid[1:-1], step[1:-1]
print(f"{sys.argv[1]:<6} run, fluid stage    best {min(fluid):.4f} ms  median {statistics.median(fluid):.4f} ms  ({len(fluid)} windows)")
print(f"{sys.argv[1]:<6} run, step unrecorded best {min(step):.4f} ms  median {statistics.median(step):.4f} ms")
PY
}

# The pure fluid: the bed's lattice without disks or body force, a uniform drift. The runs
# are packed-bed's 3000 steps, observed every 100 (its `output.every`).
UNIFORM='fluid.initial={"type":"uniform","velocity":[0.001,0]}'
i=0
while [ "$i" -lt "$ROUNDS" ]; do
  i=$((i + 1))
  echo "round $i"
  kernel bed packed-bed
  run bed packed-bed
  kernel pure packed-bed --set 'particles=[]' --set 'fluid.body_force=[0,0]' --set "$UNIFORM"
  run pure packed-bed --set 'particles=[]' --set 'fluid.body_force=[0,0]' --set "$UNIFORM"
  "$S" bench --nx 200 --ny 400 --collision trt --steps 100 --repeat 30 --json >"$TMP/b.json"
  "$PY" - "$TMP/b.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
cells = d["nx"] * d["ny"]
print(f"bare   periodic kernel    best {cells / d['mlups_best'] / 1e3:.4f} ms  median {cells / d['mlups_median'] / 1e3:.4f} ms")
PY
done
