#!/usr/bin/env bash
# The paper's whole grid to convergence on the default corpus, and its results committed as
# docs/results/paper-grid/{config.json,table.json,metrics.json,report.md} (docs/grid.md).
# Days on 2 cores: stop it and start it again at will; finished cells are skipped and the
# others resume from their last checkpoint.
#   bash benches/paper_grid.sh [WORK] [RESULTS]
# WORK (default ~/dmt22-paper-grid) holds the corpus, the feature cache, the runs and the
# report; RESULTS defaults to docs/results/paper-grid. The environment variables below narrow
# the grid for a trial (a short cell end to end); their defaults are the paper grid.
# EVALUATE_ONLY=1 trains nothing: it writes the results of the runs finished so far (a grid
# stopped part way, or still running in another shell), and status.json says which are not.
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

if [ "${EVALUATE_ONLY:-0}" != 1 ]; then
    [ -f "$work/corpus/corpus.json" ] || dmt22 synth "$work/corpus" "${corpus_args[@]}"
    dmt22 grid "$work/corpus" --out "$work/grid" --cache "$work/cache" --methods "$methods" \
        --protocols "$protocols" --filters "$filters" --seeds "$seeds" \
        --epochs "$epochs" --patience "$patience" "${train_args[@]}"
fi
mkdir -p "$results"
# status.json: every run of the grid's axes, finished (all folds predicted) or not, and how far
mapfile -t finished < <(python - "$work/grid" "$results/status.json" "$methods" "$protocols" \
    "$filters" "$seeds" <<'PY'
import json
import sys
from pathlib import Path

from dmt22._atomic import atomic_output

grid, path, methods, protocols, filters, seeds = sys.argv[1:]
per_method = dict(s.split("=") for s in seeds.split(",")) if "=" in seeds else {}
runs = {}
for m in methods.split(","):
    for p in protocols.split(","):
        for f in filters.split(","):
            for k in range(int(per_method.get(m, seeds))):
                name = f"{m}-{p}-{'filters' if f == 'on' else 'no-filters'}-seed{k}"
                info = Path(grid, name, "run.json")
                folds = json.loads(info.read_text())["folds"] if info.is_file() else []
                done = [d["name"] for d in folds if Path(grid, name, d["name"], "predictions.npz").is_file()]
                state = "finished" if folds and len(done) == len(folds) else "not run"
                if done and state != "finished":
                    state = "partly run"
                runs[name] = {"state": state, "folds_done": len(done), "folds": len(folds) or None}
with atomic_output(path) as f:
    f.write((json.dumps({"runs": runs}, indent=1) + "\n").encode())
print("\n".join(f"{grid}/{n}" for n, r in runs.items() if r["state"] == "finished"))
PY
)
[ ${#finished[@]} -gt 0 ] || { echo "no run finished yet: nothing to evaluate" >&2; exit 1; }
dmt22 evaluate "${finished[@]}" --out "$work/report" --no-plots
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
