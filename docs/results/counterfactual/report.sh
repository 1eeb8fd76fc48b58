#!/usr/bin/env bash
# After run_study.sh: (a) the exploratory takeovers (not in PLAN.md) from the first decision at
# >= 95% and >= 99% coverage, with the study's code (BRANCH_EXPLOG: the explog of the checkout
# that wrote the parents, since a branch must be simulated by the parents' own source tree);
# (b) the reports, rendered by the installed explog from the branches' DONE markers (no branch
# is run again): one takeover report per environment over both methods' parents (so that each
# run's share of the gap to its same-seed partner is computed) and the swap reports.
#   docs/results/counterfactual/report.sh RUNS OUT     e.g. runs/cf docs/results/counterfactual
set -euo pipefail
RUNS=$1 OUT=$2
EXPLOG=${EXPLOG:-.venv/bin/explog}
BRANCH_EXPLOG=${BRANCH_EXPLOG:-$EXPLOG}
PY=${PY:-.venv/bin/python}
W=${WORKERS:-2}
logs() { ls "$RUNS"/parents/"$1"/"$2"/seed[0-4]/run.mcap; }
for env in env2 env4; do
  all="$RUNS/takeover_all/$env"
  mkdir -p "$all/branches"
  for own in PI_m I_n; do  # the planned takeovers at 90%, linked, not rerun
    cp -al "$RUNS/takeover/$env/$own/branches/." "$all/branches/"
  done
  for own in PI_m I_n; do
    other=$([ "$own" = PI_m ] && echo I_n || echo PI_m)
    for log in $(logs "$env" "$own"); do
      ks=$("$PY" - "$log" <<'PY'
import sys
from explog.counterfactual import parse_steps
from recorder import read_log
log = read_log(sys.argv[1])
n = sum(1 for s in log.steps if s.goal is not None)
ks = parse_steps("cov>=0.95,cov>=0.99", n, [s.coverage for s in log.steps])
print(",".join(str(k) for k in ks))
PY
)
      if [ -n "$ks" ]; then
        "$BRANCH_EXPLOG" counterfactual "$log" --mode takeover --steps "$ks" \
          --methods "$other" --replicates 2 --workers "$W" --out "$all" > /dev/null
      fi
    done
  done
  "$EXPLOG" counterfactual $(logs "$env" PI_m) $(logs "$env" I_n) --mode takeover \
    --steps 'cov>=0.9,cov>=0.95,cov>=0.99' --methods I_n,PI_m --replicates 2 --out "$all"
  mkdir -p "$OUT/takeover/$env"
  cp "$all"/counterfactual* "$all"/regret.* "$OUT/takeover/$env/"
  for own in I_n PI_m; do
    other=$([ "$own" = PI_m ] && echo I_n || echo PI_m)
    r=$([ "$own" = I_n ] && echo 2 || echo 1)
    "$EXPLOG" counterfactual $(logs "$env" "$own") --mode swap --steps all --methods "$other" \
      --replicates "$r" --out "$RUNS/swap/$env/$own"
    mkdir -p "$OUT/swap/$env/$own"
    cp "$RUNS/swap/$env/$own"/counterfactual* "$RUNS/swap/$env/$own"/regret.* "$OUT/swap/$env/$own/"
  done
done
