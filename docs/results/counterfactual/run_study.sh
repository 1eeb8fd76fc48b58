#!/usr/bin/env bash
# The counterfactual study of PLAN.md, in its order; resumable (sweep and counterfactual keep
# finished runs and branches). Run from a checkout with its .venv:
#   docs/results/counterfactual/run_study.sh [OUT]      (default runs/cf)
set -euo pipefail
cd "$(dirname "$0")/../../.."
EXPLOG=${EXPLOG:-.venv/bin/explog}
OUT=${1:-runs/cf}
W=${WORKERS:-2}
t() { local s=$SECONDS; "$@"; echo "== $((SECONDS - s)) s: $*" >&2; }
logs() { ls "$OUT"/parents/"$1"/"$2"/seed[0-4]/run.mcap; }
# 1. parents
for env in env2 env4; do
  t "$EXPLOG" sweep "datasets/environments/$env.json" --methods PI_m,I_n --seeds 0-4 \
    --score-all --workers "$W" --out "$OUT/parents"
done
# 2. takeover from the first decision at >= 90% coverage, both directions, 2 replicates
for env in env2 env4; do
  t "$EXPLOG" counterfactual $(logs "$env" PI_m) --mode takeover --steps 'cov>=0.9' \
    --methods I_n --replicates 2 --workers "$W" --out "$OUT/takeover/$env/PI_m"
  t "$EXPLOG" counterfactual $(logs "$env" I_n) --mode takeover --steps 'cov>=0.9' \
    --methods PI_m --replicates 2 --workers "$W" --out "$OUT/takeover/$env/I_n"
done
# 3. swap of the I_n parents at every decision, 2 replicates
for env in env2 env4; do
  t "$EXPLOG" counterfactual $(logs "$env" I_n) --mode swap --steps all --methods PI_m \
    --replicates 2 --workers "$W" --out "$OUT/swap/$env/I_n"
done
# 4. swap of the PI_m parents at every decision, no replicates
for env in env2 env4; do
  t "$EXPLOG" counterfactual $(logs "$env" PI_m) --mode swap --steps all --methods I_n \
    --replicates 0 --workers "$W" --out "$OUT/swap/$env/PI_m"
done
# 5. the PI_m parents' swap floors: 1 replicate per decision (same report folder: the swap
#    branches of step 4 are kept and the report is rewritten with the floors)
for env in env2 env4; do
  t "$EXPLOG" counterfactual $(logs "$env" PI_m) --mode swap --steps all --methods I_n \
    --replicates 1 --workers "$W" --out "$OUT/swap/$env/PI_m"
done
