#!/usr/bin/env bash
# The paper's whole grid to convergence on the default corpus, and its results committed as
# docs/results/paper-grid/{config.json,table.json,metrics.json,report.md} (docs/grid.md).
# Days on 2 cores: stop it and start it again at will; finished cells are skipped and the
# others resume from their last checkpoint.
#   bash benches/paper_grid.sh [WORK] [RESULTS]
# WORK (default ~/dmt22-paper-grid) holds the corpus, the feature cache, the runs and the
# report; RESULTS defaults to docs/results/paper-grid. The environment variables below narrow
# the grid for a trial (a short cell end to end); their defaults are the paper grid.
set -euo pipefail
work=${1:-$HOME/dmt22-paper-grid}
results=${2:-docs/results/paper-grid}
read -r -a corpus_args <<< "${CORPUS_ARGS:-}"   # dmt22 synth's defaults: 5 subjects, 4 takes, 25 s
methods=${METHODS:-rn-roi,lrcn-tbr}
protocols=${PROTOCOLS:-loso,random,s5-left,s5-right}
filters=${FILTERS:-on,off}
seeds=${SEEDS:-rn-roi=3,lrcn-tbr=2}
epochs=${EPOCHS:-40}
patience=${PATIENCE:-8}
read -r -a train_args <<< "${TRAIN_ARGS:---batch-size 16 --window-steps 128 --windows-per-recording 4 --lr 0.003 --hidden 64}"

[ -f "$work/corpus/corpus.json" ] || dmt22 synth "$work/corpus" "${corpus_args[@]}"
dmt22 grid "$work/corpus" --out "$work/grid" --cache "$work/cache" --methods "$methods" \
    --protocols "$protocols" --filters "$filters" --seeds "$seeds" \
    --epochs "$epochs" --patience "$patience" "${train_args[@]}"
dmt22 evaluate "$work"/grid/*-seed* --out "$work/report" --no-plots
mkdir -p "$results"
cp "$work/report/table.json" "$work/report/metrics.json" "$work/report/report.md" "$results/"
python - "$results/config.json" "$epochs" "$patience" "$methods" "$protocols" "$filters" \
    "$seeds" "${#corpus_args[@]}" "${corpus_args[@]}" "${train_args[@]}" <<'PY'
import json
import sys

from dmt22 import __version__
from dmt22._atomic import atomic_output

path, epochs, patience, methods, protocols, filters, seeds, n, *rest = sys.argv[1:]
config = {
    "dmt22": __version__,
    "corpus_args": rest[: int(n)],
    "epochs": int(epochs),
    "patience": int(patience),
    "train_args": rest[int(n) :],
    "grid_args": ["--methods", methods, "--protocols", protocols, "--filters", filters,
                  "--seeds", seeds],
    "rerun_one_cell": "dmt22 train CORPUS --out RUN --method M --protocol P "
    "--filters|--no-filters --seed K --epochs E --patience N TRAIN_ARGS",
}
with atomic_output(path) as f:
    f.write((json.dumps(config, indent=1) + "\n").encode())
PY
echo "results in $results"
