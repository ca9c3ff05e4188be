#!/usr/bin/env bash
# The classifiers' results table (README): both methods x four protocols x filters on/off on the
# synthetic corpus, then one report. Long (hours on 2 cores for LRCN-TBR); not a test.
#   bash benches/train_all.sh [CORPUS] [RUNS] [METHODS] [PROTOCOLS]
# CORPUS defaults to /tmp/dmt22-corpus (written by dmt22 synth when missing), RUNS to
# /tmp/dmt22-runs, METHODS to "rn-roi lrcn-tbr", PROTOCOLS to "loso random s5-left s5-right".
# Runs already finished are skipped (--resume), so it can be stopped and started again.
set -euo pipefail
corpus=${1:-/tmp/dmt22-corpus}
runs=${2:-/tmp/dmt22-runs}
methods=${3:-rn-roi lrcn-tbr}
protocols=${4:-loso random s5-left s5-right}
[ -f "$corpus/corpus.json" ] || dmt22 synth "$corpus"
for method in $methods; do
    opts=()
    # LRCN-TBR: a CNN per 30 ms frame; fewer windows and epochs to fit a CPU
    [ "$method" = lrcn-tbr ] && opts=(--epochs 10 --patience 3 --windows-per-recording 2 --repeats 1)
    for protocol in $protocols; do
        for filters in filters no-filters; do
            out="$runs/$method-$protocol-$filters"
            [ -f "$out/run.json" ] && resume=(--resume) || resume=()
            dmt22 train "$corpus" --out "$out" --method "$method" --protocol "$protocol" \
                "--$filters" "${opts[@]}" "${resume[@]}"
        done
    done
done
dmt22 evaluate $(dirname "$runs"/*/run.json) --out "$runs/report"
