#!/usr/bin/env bash
# Runs the benches whose figures docs/performance.md reports, one after
# another (on two cores a bench beside another measures both), each printing
# its own table. With names, only those: ./scripts/bench.sh perception queue_load
#
#   analyze      mars-core: risk assessment and the full loop by object count
#   perception   mars-perception: each model and photo to scene (needs the models)
#   dashboard    mars-server: the analysis page rendered, upload to ranked risks
#   queue_load   mars-server: robots leasing and acking over HTTP (MARS_BENCH_ROBOTS,
#                MARS_BENCH_BACKENDS; PostgreSQL from MARS_TEST_POSTGRES when reachable)
#   alerts       mars-server: analysis to webhook and to Home Assistant over MQTT
#   watch        mars-server: what an unchanged and a changed watched frame cost
set -euo pipefail
cd "$(dirname "$0")/.."
all=(analyze perception dashboard queue_load alerts watch)
chosen=("$@")
[ "${#chosen[@]}" -gt 0 ] || chosen=("${all[@]}")
for b in "${chosen[@]}"; do
  case "$b" in
    analyze) pkg=mars-core ;;
    perception) pkg=mars-perception ;;
    dashboard|queue_load|alerts|watch) pkg=mars-server ;;
    *) echo "bench.sh: no bench $b (one of: ${all[*]})" >&2; exit 2 ;;
  esac
  printf '\n== %s (cargo bench -p %s --bench %s)\n' "$b" "$pkg" "$b"
  cargo bench --locked -p "$pkg" --bench "$b"
done
