#!/usr/bin/env bash
# Scale-out (BENCHMARKS.md): 300 sessions of the load generator through nginx against two lab
# servers on one PostgreSQL database, and against one server alone on the same kind of database,
# interleaved, each series on a fresh database; then the store's write latency (BM_SaveRun10s)
# on PostgreSQL beside SQLite's. On 2 cores this measures the overhead of the cluster path, not
# capacity. The PostgreSQL cluster is a throwaway one (tests/support/pg-cluster) with fsync on.
#   bench/cluster_ab.sh [ROUNDS] [SESSIONS] [DURATION_S]
set -u
ROOT=$(cd "$(dirname "$0")/.." && pwd)
rounds=${1:-2}; sessions=${2:-300}; duration=${3:-20}
BIN=$ROOT/build/release/server/maglev-lab
MIG=$ROOT/migrations
state=$(mktemp -u /tmp/maglev-bench-pg.XXXXXX)
PG_CLUSTER_FSYNC=on "$ROOT/tests/support/pg-cluster" start "$state" >/dev/null || exit 1
trap '"$ROOT/tests/support/pg-cluster" stop "$state"' EXIT
URL=$(sed -n 's/^URL=//p' "$state")
BASE=${URL%/postgres}

serve() {   # serve ID DB LOG
  $BIN serve --port 0 --database "$BASE/$2" --migrations "$MIG" --password-cost minimal \
    --server-id "$1" --trusted-proxies 127.0.0.1 --max-user-storage-bytes 0 \
    --max-sessions-per-user 10000 --max-sessions-total 10000 > "$3" 2>&1 &
  echo $!
}
port_of() { for i in $(seq 1 100); do grep -q "serving http" "$1" && break; sleep 0.1; done
            grep -o "serving http://127.0.0.1:[0-9]*" "$1" | grep -o "[0-9]*$"; }

series() {   # series LABEL SERVERS(1|2)
  local dir db a b pa pb port pw ngx
  dir=$(mktemp -d); db=bench_$$_$RANDOM
  psql -q "$URL" -c "CREATE DATABASE $db" >/dev/null
  a=$(serve a "$db" "$dir/a.log"); pa=$(port_of "$dir/a.log")
  pw=$(grep -o "demo instructor: user 'instructor', password '[^']*'" "$dir/a.log" | sed "s/.*password '//; s/'//")
  port=$pa; b=""; ngx=""
  if [ "$2" = 2 ]; then
    b=$(serve b "$db" "$dir/b.log"); pb=$(port_of "$dir/b.log")
    mkdir -p "$dir/nginx/tmp"; cp "$ROOT/deploy/nginx.conf" "$dir/nginx/"
    printf 'upstream maglev_lab {\n  server 127.0.0.1:%s;\n  server 127.0.0.1:%s;\n}\n' "$pa" "$pb" > "$dir/nginx/maglev-upstreams.conf"
    port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
    echo "listen 127.0.0.1:$port;" > "$dir/nginx/maglev-listen.conf"
    nginx -p "$dir/nginx" -c "$dir/nginx/nginx.conf" -g "daemon off;" & ngx=$!
    sleep 0.5
  fi
  echo "== $1 (port $port, load $(cut -d' ' -f1-3 /proc/loadavg))"
  "$ROOT/build/release/bench/load_generator" --port "$port" --user instructor --password "$pw" \
    --sessions "$sessions" --duration "$duration" --document "$ROOT/examples/quanser_cori_steps.json" \
    --server-pid "$a" 2>&1 | tail -4
  [ -n "$ngx" ] && kill -TERM "$ngx"
  [ -n "$b" ] && kill -TERM "$b"
  kill -TERM "$a"; wait 2>/dev/null
  psql -q "$URL" -c "DROP DATABASE IF EXISTS $db WITH (FORCE)" >/dev/null
  rm -rf "$dir"
}

for r in $(seq 1 "$rounds"); do
  series "two servers behind nginx, round $r" 2
  series "one server alone, round $r" 1
done
echo "== store write latency (BM_SaveRun10s: /0 SQLite, /1 PostgreSQL with fsync on)"
MAGLEV_BENCH_POSTGRESQL=$URL "$ROOT/build/release/bench/store_benchmark" --benchmark_filter=BM_SaveRun10s 2>&1 | grep -E 'BM_|Run on|CPU'
