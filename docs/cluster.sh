#!/usr/bin/env bash
# Jobs per minute of a service spread over processes: one API process (`serve --workers 0`)
# and 1, 2, then 3 worker processes (`slurry worker --threads 1`) on PostgreSQL, all on this
# machine, for a short scenario (the settling disk, IMB, 100 x 300 cells, 500 steps).
# The jobs are queued first; the clock runs from the workers' start to the last job's end.
#
#   docs/cluster.sh [BIN] [JOBS]      (default target/release/slurry, 24 jobs)
#
# PostgreSQL is the server SLURRY_TEST_POSTGRES names (default the local one); a database of
# the script's own is made there for each count and dropped after. With SLURRY_CLUSTER_MOTO
# set to a moto_server binary (pip install "moto[server]"), the job files go to an S3 bucket of
# that server (--artifacts s3://slurry-bench/N) and every process has a data dir of its own;
# otherwise they share one directory.
set -euo pipefail
BIN=${1:-target/release/slurry}
JOBS=${2:-24}
PG=${SLURRY_TEST_POSTGRES:-postgres://postgres@127.0.0.1:5432/postgres}
PORT=18090
SCENE=$(python3 - <<'EOF'
import json
s = json.load(open("scenarios/settling-disk.json"))
s["coupling"]["method"] = "imb"
s["domain"]["spacing"] = 0.0002
s["time"]["duration"] = 0.4
s.setdefault("output", {})["every"] = 25
print(json.dumps(s))
EOF
)
PIDS=()
DB=
MOTO=${SLURRY_CLUSTER_MOTO:-}
if [ -n "$MOTO" ]; then
  "$MOTO" -H 127.0.0.1 -p 18091 >/dev/null 2>&1 &
  MOTO_PID=$!
  for _ in $(seq 1 100); do curl -sf -o /dev/null -X PUT http://127.0.0.1:18091/slurry-bench && break; sleep 0.1; done
  export AWS_ENDPOINT_URL=http://127.0.0.1:18091 AWS_REGION=us-east-1 \
    AWS_ACCESS_KEY_ID=bench AWS_SECRET_ACCESS_KEY=bench
fi
cleanup() { for p in "${PIDS[@]}"; do kill -9 "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done; }
# On any exit, also the database of the count under way.
trap 'cleanup; [ -z "${MOTO_PID:-}" ] || kill -9 "$MOTO_PID" 2>/dev/null; [ -z "$DB" ] || psql "$PG" -qc "DROP DATABASE IF EXISTS $DB WITH (FORCE)" >/dev/null' EXIT
printf '| workers | jobs | seconds | jobs per minute |\n|---|---|---|---|\n'
for n in 1 2 3; do
  db=slurry_cluster_$$_$n
  psql "$PG" -qc "CREATE DATABASE $db" >/dev/null
  DB=$db
  url="${PG%/*}/$db"
  dir=$(mktemp -d)
  files="$dir/jobs"
  [ -z "$MOTO" ] || files="s3://slurry-bench/$n"
  "$BIN" serve --addr 127.0.0.1:$PORT --workers 0 --no-auth --queue-limit 1000 \
    --database "$url" --artifacts "$files" --data-dir "$dir/api" 2>/dev/null &
  PIDS+=($!)
  for _ in $(seq 1 100); do "$BIN" health --server http://127.0.0.1:$PORT 2>/dev/null && break; sleep 0.1; done
  for _ in $(seq 1 "$JOBS"); do
    curl -sf -o /dev/null -X POST -H 'Content-Type: application/json' --data "$SCENE" \
      http://127.0.0.1:$PORT/v1/jobs
  done
  start=$(date +%s.%N)
  for k in $(seq 1 "$n"); do
    "$BIN" worker --workers 1 --threads 1 --database "$url" --artifacts "$files" \
      --data-dir "$dir/worker-$k" 2>/dev/null &
    PIDS+=($!)
  done
  while [ "$(psql "$url" -Atc "SELECT COUNT(*) FROM jobs WHERE status IN ('successful','failed','dismissed')")" -lt "$JOBS" ]; do
    sleep 0.1
  done
  end=$(date +%s.%N)
  failed=$(psql "$url" -Atc "SELECT COUNT(*) FROM jobs WHERE status <> 'successful'")
  [ "$failed" = 0 ] || { echo "$failed jobs did not succeed"; exit 1; }
  python3 -c "s=$end-$start; print(f'| $n | $JOBS | {s:.1f} | {60*$JOBS/s:.0f} |')"
  cleanup
  PIDS=()
  sleep 0.5
  psql "$PG" -qc "DROP DATABASE $db WITH (FORCE)" >/dev/null
  DB=
  rm -rf "$dir"
done
