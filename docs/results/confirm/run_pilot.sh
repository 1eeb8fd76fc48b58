#!/usr/bin/env bash
# The confirmatory study's pilot (plan.md, "Pilot"): seeds 0-2 (used before, not the study's),
# I_n, I_m, PI_m, env1-env4, at the study's lambda 0.5 per metre, once without the stopping rule
# and once with planner.stop_frontier_m = 1.0. Resumable. Then: pilot.py.
#
#   mkdir -p runs/confirm_pilot && nohup docs/results/confirm/run_pilot.sh > runs/confirm_pilot/pilot.log 2>&1 &
set -euo pipefail
cd "$(dirname "$0")/../../.."
EXPLOG=${EXPLOG:-.venv/bin/explog}
OUT=${OUT:-runs/confirm_pilot}
WORKERS=${WORKERS:-2}
ENVS=(datasets/environments/env1.json datasets/environments/env2.json
      datasets/environments/env3.json datasets/environments/env4.json)
mkdir -p "$OUT"
stamp() { echo "[$(date -u +%FT%TZ)] $*"; }
stamp "commit $(git rev-parse HEAD); load $(cut -d' ' -f1-3 /proc/loadavg)"
for arm in full stop1.0; do
  extra=()
  [ "$arm" = stop1.0 ] && extra=(--grid planner.stop_frontier_m=1.0)
  t0=$(date +%s)
  stamp "start $arm"
  "$EXPLOG" sweep "${ENVS[@]}" --out "$OUT/$arm" --seeds 0-2 --workers "$WORKERS" \
    --methods I_n,I_m,PI_m --grid planner.distance_weight_per_m=0.5 "${extra[@]}"
  stamp "done $arm in $(( $(date +%s) - t0 )) s; load $(cut -d' ' -f1-3 /proc/loadavg)"
done
