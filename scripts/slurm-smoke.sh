#!/usr/bin/env bash
# Slurm end-to-end check (issue 7): on a single-node Slurm cluster on localhost (.ci/slurm-cluster.sh),
# submit the smoke study as a job array plus its afterok report job, wait for them, and check that the
# study's Parquet files are byte-identical to those of a local `granstudy run` of the same study.
# The daemons are stopped by their pids on exit.
set -euo pipefail
cd "$(dirname "$0")/.."
# The binary under test: $GRANSTUDY_BIN (set by tests/external.rs), else the release build.
bin="${GRANSTUDY_BIN:-$(pwd)/${CARGO_TARGET_DIR:-target}/release/granstudy}"
[ -x "$bin" ] || bin="${CARGO_TARGET_DIR:-target}/release/granstudy"
work="$(mktemp -d /tmp/granstudy-slurm-smoke.XXXXXX)"
cluster="$work/cluster"
cleanup() {
    .ci/slurm-cluster.sh stop "$cluster" || true
    rm -rf "$work"
}
trap cleanup EXIT
.ci/slurm-cluster.sh start "$cluster"
export SLURM_CONF="$cluster/slurm.conf"

out=$("$bin" slurm studies/smoke.toml --submit --cache-dir "$work/cache" --reports-dir "$work/reports" --out "$work/slurm")
echo "$out"
array=$(echo "$out" | sed -n 's/^submitted array job \([0-9]*\).*/\1/p')
report=$(echo "$out" | sed -n 's/^submitted report job \([0-9]*\).*/\1/p')
[ -n "$array" ] && [ -n "$report" ] || { echo "no job ids in the output" >&2; exit 1; }

# Wait (at most 5 min) until neither job is queued or running.
for _ in $(seq 1 300); do
    if [ -z "$(squeue -h -j "$array,$report" 2>/dev/null)" ]; then break; fi
    sleep 1
done
if [ -n "$(squeue -h -j "$array,$report" 2>/dev/null)" ]; then
    echo "jobs still queued after 5 min:" >&2; squeue >&2; exit 1
fi
for f in "$work"/slurm/logs/*; do echo "== $f"; cat "$f"; done

# Every task wrote its status record; the report exists.
n=$("$bin" plan studies/smoke.toml --cache-dir "$work/cache" | grep -c '  cached' || true)
echo "cached points after the array: $n"
for s in "$work"/cache/status/smoke/point-*.json; do
    grep -q '"state":"done"' "$s" || { echo "task not done: $(cat "$s")" >&2; exit 1; }
done
[ -f "$work/reports/smoke/report.md" ] || { echo "the report job wrote no report" >&2; exit 1; }

# The same study run locally gives byte-identical Parquet files.
"$bin" run studies/smoke.toml --quiet --cache-dir "$work/local-cache" --reports-dir "$work/local-reports"
for f in profiles.parquet series.parquet; do
    cmp "$work/reports/smoke/$f" "$work/local-reports/smoke/$f"
done
echo "slurm smoke: OK (array $array, report $report; Parquet identical to a local run)"
