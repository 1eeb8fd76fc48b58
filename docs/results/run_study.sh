#!/usr/bin/env bash
# The reproduction and its pre-registered sensitivity study (docs/results/sensitivity_plan.md),
# one `explog sweep` per cell family. Resumable: rerun the same command after an interruption or
# a restart and every finished run whose configuration, source and weights hashes match is kept.
#
#   nohup docs/results/run_study.sh > runs/study/study.log 2>&1 &
#
# Parts can be run alone: docs/results/run_study.sh headline lambda offset replan small houseexpo
set -euo pipefail
cd "$(dirname "$0")/../.."
EXPLOG=${EXPLOG:-.venv/bin/explog}
OUT=${OUT:-runs/study}
WORKERS=${WORKERS:-2}
ENVS=(datasets/environments/env1.json datasets/environments/env2.json
      datasets/environments/env3.json datasets/environments/env4.json)
FIVE=I_n,I_v,I_m,PI_v,PI_m
SEEDS=0-9
parts=("$@")
[ ${#parts[@]} -gt 0 ] || parts=(headline lambda offset replan small houseexpo)
mkdir -p "$OUT"
stamp() { echo "[$(date -u +%FT%TZ)] $*"; }
for part in "${parts[@]}"; do
  stamp "start $part"
  t0=$(date +%s)
  case $part in
    headline)  # 4 envs x 7 methods x 10 seeds, every metric scored at every step
      "$EXPLOG" sweep "${ENVS[@]}" --out "$OUT/headline" --seeds $SEEDS --workers "$WORKERS" \
        --methods I_n,I_v,I_m,PI_v,PI_var1,PI_var2,PI_m --score-all ;;
    lambda)    # axis 1: lambda = 0.1, 0.2 (0.05 is the headline)
      "$EXPLOG" sweep "${ENVS[@]}" --out "$OUT/lambda" --seeds $SEEDS --workers "$WORKERS" \
        --methods $FIVE --grid planner.distance_weight_per_m=0.1,0.2 ;;
    offset)    # axis 3: grid offset 2.5 cm (0 is the headline)
      "$EXPLOG" sweep "${ENVS[@]}" --out "$OUT/offset" --seeds $SEEDS --workers "$WORKERS" \
        --methods $FIVE --grid mapping.grid_offset_m=0.025 ;;
    replan)    # axis 4: re-decide when the goal frontier shrinks below min_frontier_cells
      "$EXPLOG" sweep "${ENVS[@]}" --out "$OUT/replan" --seeds $SEEDS --workers "$WORKERS" \
        --methods $FIVE --grid planner.replan_when_shrunk=true ;;
    small)     # axis 5: four smaller generated houses (datasets/environments/small/)
      "$EXPLOG" sweep datasets/environments/small/small_200{1,2,3,4}.json --out "$OUT/size" \
        --seeds $SEEDS --workers "$WORKERS" --methods $FIVE ;;
    houseexpo) # axis 5: the two real HouseExpo plans
      "$EXPLOG" sweep tests/data/0004d52d1aeeb8ae6de39d6bd993e992.json \
        tests/data/0a1b29dba355df2ab02630133187bfab.json --out "$OUT/size" \
        --seeds $SEEDS --workers "$WORKERS" --methods $FIVE ;;
    *) echo "unknown part: $part" >&2; exit 2 ;;
  esac
  stamp "done $part in $(( $(date +%s) - t0 )) s"
done
