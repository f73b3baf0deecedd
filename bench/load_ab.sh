#!/usr/bin/env bash
# One load series of bench/load_generator against a fresh server (BENCHMARKS.md, "Hardening"):
#   MIG=MIGRATIONS_DIR bench/load_ab.sh SERVER_BINARY LABEL [extra serve options]
# One load series: $1 = server binary, $2 = label, rest = extra server options
set -u
ROOT=$(cd "$(dirname "$0")/.." && pwd)
bin=$1; label=$2; shift 2
MIG=${MIG:?}
dir=$(mktemp -d)
$bin serve --port 0 --database $dir/lab.sqlite --migrations $MIG --password-cost minimal \
  --max-sessions-per-user 10000 --max-sessions-total 10000 "$@" > $dir/out.log 2>&1 &
pid=$!
for i in $(seq 1 100); do grep -q "serving http" $dir/out.log && break; sleep 0.1; done
port=$(grep -o "serving http://127.0.0.1:[0-9]*" $dir/out.log | grep -o "[0-9]*$")
pw=$(grep -o "demo instructor: user 'instructor', password '[^']*'" $dir/out.log | sed "s/.*password '//; s/'//")
echo "== $label (port $port, pid $pid, load $(cut -d' ' -f1-3 /proc/loadavg))"
"$ROOT/build/release/bench/load_generator" --port $port --user instructor --password "$pw" \
  --sessions 100,200,500 --duration 20 --document "$ROOT/examples/quanser_cori_steps.json" --server-pid $pid 2>&1 | tail -6
kill -TERM $pid; wait $pid 2>/dev/null
rm -rf $dir
