#!/usr/bin/env bash
# The second pre-registered study (docs/results/why/plan.md): every cell of the plan, in the
# plan's order, one `explog sweep` per cell. Resumable: rerun the same command after an
# interruption and every finished run whose configuration, source and weights hashes match is
# kept (a code change between the two invocations reruns what it touches, as the plan requires).
#
#   mkdir -p runs/why && nohup docs/results/why/run_why.sh > runs/why/why.log 2>&1 &
#
# Then the results and verdicts (analysis/why.py; axis 6, the stopping rule, is computed from
# the baseline logs there; a cell not run yet is reported as not run):
#
#   .venv/bin/explog study runs/why --plan why --out docs/results/why
#
# Parts can be run alone, e.g. docs/results/why/run_why.sh baseline oracle
set -euo pipefail
cd "$(dirname "$0")/../../.."
EXPLOG=${EXPLOG:-.venv/bin/explog}
OUT=${OUT:-runs/why}
WORKERS=${WORKERS:-2}
# The plan's order of environments within a cell: env2, env4, env1, env3.
ENVS=(datasets/environments/env2.json datasets/environments/env4.json
      datasets/environments/env1.json datasets/environments/env3.json)
THREE=I_n,I_m,PI_m
SEEDS=0-9
parts=("$@")
# The plan's order of cells: the most informative first.
[ ${#parts[@]} -gt 0 ] || parts=(baseline oracle lambda0.5 periodic3 minfront15 segment0.05 \
                                  lambda1.0 periodic1 minfront30 segment0.1)
mkdir -p "$OUT"
stamp() { echo "[$(date -u +%FT%TZ)] $*"; }
sweep() {  # sweep CELL METHODS [--grid F=V ...]
  local cell=$1 methods=$2
  shift 2
  "$EXPLOG" sweep "${ENVS[@]}" --out "$OUT/$cell" --seeds $SEEDS --workers "$WORKERS" \
    --methods "$methods" "$@"
}
stamp "commit $(git rev-parse HEAD 2>/dev/null || echo unknown); load $(cut -d' ' -f1-3 /proc/loadavg)"
for part in "${parts[@]}"; do
  stamp "start $part"
  t0=$(date +%s)
  case $part in
    baseline)     sweep baseline $THREE ;;
    oracle)       sweep oracle PI_m,PI_v --grid prediction.source=ground_truth ;;
    lambda0.5)    sweep lambda0.5 $THREE --grid planner.distance_weight_per_m=0.5 ;;
    lambda1.0)    sweep lambda1.0 $THREE --grid planner.distance_weight_per_m=1.0 ;;
    periodic3)    sweep periodic3 $THREE --grid planner.replanning=periodic \
                    --grid planner.replan_period_s=3.0 ;;
    periodic1)    sweep periodic1 $THREE --grid planner.replanning=periodic \
                    --grid planner.replan_period_s=1.0 ;;
    minfront15)   sweep minfront15 $THREE --grid planner.min_frontier_cells=15 ;;
    minfront30)   sweep minfront30 $THREE --grid planner.min_frontier_cells=30 ;;
    segment0.05)  sweep segment0.05 $THREE --grid sensor.wall_model=segment \
                    --grid sensor.range_noise_std_m=0.05 ;;
    segment0.1)   sweep segment0.1 $THREE --grid sensor.wall_model=segment \
                    --grid sensor.range_noise_std_m=0.1 ;;
    *) echo "unknown part: $part" >&2; exit 2 ;;
  esac
  stamp "done $part in $(( $(date +%s) - t0 )) s; load $(cut -d' ' -f1-3 /proc/loadavg)"
done
