#!/usr/bin/env bash
# The confirmatory study's runs (docs/results/confirm/plan.md), in the plan's order: the
# lambda-0.5 cell (seven methods), then the control (I_m and PI_m at the shipped 0.05 per metre).
# Seeds 10-29, the shipped `cpu` network, no stopping rule (the frontier-size arm is read off
# these logs by cut.py). Resumable: rerun the same command after an interruption and every
# finished run whose configuration, source and weights hashes match is kept.
#
#   mkdir -p runs/confirm && nohup docs/results/confirm/run_confirm.sh > runs/confirm/confirm.log 2>&1 &
#
# Then: .venv/bin/python docs/results/confirm/analyse.py runs/confirm
set -euo pipefail
cd "$(dirname "$0")/../../.."
EXPLOG=${EXPLOG:-.venv/bin/explog}
OUT=${OUT:-runs/confirm}
WORKERS=${WORKERS:-2}
# The plan's order of environments within a cell: env2, env4, env1, env3.
ENVS=(datasets/environments/env2.json datasets/environments/env4.json
      datasets/environments/env1.json datasets/environments/env3.json)
SEEDS=10-29
parts=("$@")
[ ${#parts[@]} -gt 0 ] || parts=(lambda0.5 control)
mkdir -p "$OUT"
stamp() { echo "[$(date -u +%FT%TZ)] $*"; }
stamp "commit $(git rev-parse HEAD 2>/dev/null || echo unknown); load $(cut -d' ' -f1-3 /proc/loadavg)"
for part in "${parts[@]}"; do
  stamp "start $part"
  t0=$(date +%s)
  case $part in
    lambda0.5) "$EXPLOG" sweep "${ENVS[@]}" --out "$OUT/lambda0.5" --seeds $SEEDS \
                 --workers "$WORKERS" --methods I_n,I_v,I_m,PI_v,PI_var1,PI_var2,PI_m \
                 --grid planner.distance_weight_per_m=0.5 ;;
    control)   "$EXPLOG" sweep "${ENVS[@]}" --out "$OUT/control" --seeds $SEEDS \
                 --workers "$WORKERS" --methods I_m,PI_m ;;
    *) echo "unknown part: $part" >&2; exit 2 ;;
  esac
  stamp "done $part in $(( $(date +%s) - t0 )) s; load $(cut -d' ' -f1-3 /proc/loadavg)"
done
