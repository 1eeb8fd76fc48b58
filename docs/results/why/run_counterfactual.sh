#!/usr/bin/env bash
# The plan's counterfactual analysis (docs/results/why/plan.md, "Counterfactual analysis"): for a
# cell and environment where the fastest method (total exploration time) differs from the
# baseline's, `takeover` branches from the first decision at 90% coverage or more, seeds 0-4, in
# both directions between PI_m and the other method of the flip: PI_m's runs continued by the
# other method, and the other method's runs continued by PI_m. Resumable (explog counterfactual
# keeps finished branches).
#
#   docs/results/why/run_counterfactual.sh CELL ENV OTHER   e.g.  lambda0.5 env2 I_n
set -euo pipefail
cd "$(dirname "$0")/../../.."
EXPLOG=${EXPLOG:-.venv/bin/explog}
RUNS=${RUNS:-runs/why}
OUT=${OUT:-runs/why_counterfactual}
WORKERS=${WORKERS:-1}
cell=$1 env=$2 other=$3
logs() { ls "$RUNS/$cell/$env/$1"/*/seed[0-4]/run.mcap 2>/dev/null || ls "$RUNS/$cell/$env/$1"/seed[0-4]/run.mcap; }
"$EXPLOG" counterfactual $(logs PI_m) --steps 'cov>=0.9' --methods "$other" --mode takeover \
  --workers "$WORKERS" --out "$OUT/$cell/$env/PI_m_then_$other"
"$EXPLOG" counterfactual $(logs "$other") --steps 'cov>=0.9' --methods PI_m --mode takeover \
  --workers "$WORKERS" --out "$OUT/$cell/$env/${other}_then_PI_m"
