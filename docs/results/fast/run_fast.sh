#!/usr/bin/env bash
# Issue 27 item 3: does the predictor change the result? PI_m with `prediction.model=fast`,
# env1-env4 x seeds 0-9 (40 runs), analysed beside the committed headline's I_n, I_m and PI_m
# (`cpu`) runs, paired by seed, into docs/results/fast/ (Table II with `PI_m (fast)` beside
# `PI_m`, paired statistics, figures).
#
#   nohup docs/results/fast/run_fast.sh > runs/fast/fast.log 2>&1 &
#
# Resumable: rerun the same command after an interruption or a restart; every finished run whose
# configuration, source and weights hashes match is kept (explog sweep). Parts can be run alone:
#   docs/results/fast/run_fast.sh runs | pair | analyze
#
# The headline's logs are read from $HEADLINE (default runs/study/headline, written by
# `docs/results/run_study.sh headline`); they are hard-linked (copied across file systems) into
# $OUT/paired beside the fast runs, since `explog analyze` reads one folder. The two groups carry
# different source hashes (the headline's commit and this one), hence --allow-mixed: the
# `prediction.model` field is left out of a default run's configuration, so this commit leaves
# cpu runs unchanged. A fast run's n_s is part of its variant, not another setup
# (analysis.variants), so PI_m (fast) pairs with PI_m, I_n and I_m by seed.
set -euo pipefail
cd "$(dirname "$0")/../../.."
EXPLOG=${EXPLOG:-.venv/bin/explog}
OUT=${OUT:-runs/fast}
HEADLINE=${HEADLINE:-runs/study/headline}
REPORT=${REPORT:-docs/results/fast}
WORKERS=${WORKERS:-2}
SEEDS=${SEEDS:-0-9}
PAIRED=${PAIRED:-I_n I_m PI_m}  # headline methods analysed beside PI_m (fast)
read -r -a ENVS <<< "${ENVS:-datasets/environments/env1.json datasets/environments/env2.json datasets/environments/env3.json datasets/environments/env4.json}"
parts=("$@")
[ ${#parts[@]} -gt 0 ] || parts=(runs pair analyze)
mkdir -p "$OUT"
stamp() { echo "[$(date -u +%FT%TZ)] $*"; }
link() { mkdir -p "$(dirname "$2")"; ln -f "$1" "$2" 2>/dev/null || cp -f "$1" "$2"; }
for part in "${parts[@]}"; do
  stamp "start $part"
  t0=$(date +%s)
  case $part in
    runs)     # 4 envs x PI_m x 10 seeds with the fast predictor (no --score-all: the goal
              # follows the method either way, and setup hashes leave score_all out)
      "$EXPLOG" sweep "${ENVS[@]}" --out "$OUT/runs" --seeds "$SEEDS" --workers "$WORKERS" \
        --methods PI_m --grid prediction.model=fast ;;
    pair)     # one folder: the headline's runs of $PAIRED and the fast runs, as links
      rm -rf "$OUT/paired"
      n=0
      for env in "${ENVS[@]}"; do
        stem=$(basename "$env" .json)
        for method in $PAIRED; do
          for log in "$HEADLINE/$stem/$method"/seed*/run.mcap; do
            [ -f "$log" ] || { echo "missing headline runs: $HEADLINE/$stem/$method" >&2; exit 2; }
            link "$log" "$OUT/paired/headline/$stem/$method/$(basename "$(dirname "$log")")/run.mcap"
            n=$((n + 1))
          done
        done
      done
      while IFS= read -r log; do
        link "$log" "$OUT/paired/fast/${log#"$OUT/runs/"}"
        n=$((n + 1))
      done < <(find "$OUT/runs" -name run.mcap | sort)
      stamp "linked $n logs into $OUT/paired" ;;
    analyze)  # Table II (PI_m (fast) beside PI_m), paired statistics, figures
      "$EXPLOG" analyze "$OUT/paired" --out "$REPORT" --allow-mixed --overwrite \
        --no-ground-truth --no-progress ;;
    *) echo "unknown part: $part" >&2; exit 2 ;;
  esac
  stamp "done $part in $(( $(date +%s) - t0 )) s"
done
