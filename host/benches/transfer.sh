#!/usr/bin/env bash
# Cross-task transfer through a registry (BENCHMARKS.md, "Units across tasks"): a source search on
# each of the ant and the humanoid, its best units pushed to a local registry, then searches on the
# other robot seeded from them (`evolve --kb-from`, the units recompiled for it) against searches
# from an empty knowledge base, SEEDS seeds each, offline proposer, a small budget.
#
#   bash host/benches/transfer.sh [OUT] [SEEDS]
#
# Needs Debian's docker-registry and a release build (`cargo build --release -p sdkre`). Prints
# one line per target run and writes OUT/transfer.json.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-runs/transfer}
SEEDS=${2:-3}
SDKRE=${SDKRE:-target/release/sdkre}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
export SDKRE_CONFIG_DIR="$OUT/cfg"
PORT=${PORT:-5123}
REG=127.0.0.1:$PORT
cat > "$OUT/registry.yml" <<EOF
version: 0.1
log:
  level: error
storage:
  filesystem:
    rootdirectory: $OUT/registry
http:
  addr: $REG
  secret: transfer
EOF
docker-registry serve "$OUT/registry.yml" > "$OUT/registry.log" 2>&1 &
REGPID=$!
trap 'kill $REGPID 2>/dev/null || true' EXIT
sleep 1
[ -f "$SDKRE_CONFIG_DIR/key.toml" ] || { "$SDKRE" key new --name transfer-bench >/dev/null; "$SDKRE" key trust "$SDKRE_CONFIG_DIR/key.pub.toml" >/dev/null; }

# Small budgets: the ant trains at about 10 k env-steps/s here, the humanoid several times slower.
steps() { case $1 in ant) echo 300000 ;; humanoid) echo 100000 ;; esac; }
evolve() { # TASK OUTDIR SEED [extra...]
    local task=$1 dir=$2 seed=$3; shift 3
    if [ -f "$dir/summary.json" ]; then return; fi
    if [ -f "$dir/config.json" ]; then
        "$SDKRE" evolve --resume "$dir" > "$dir.log" 2>&1
    else
        "$SDKRE" evolve --task "$task" --iterations 2 --samples 4 --train-steps "$(steps "$task")" \
            --seed "$seed" --out "$dir" "$@" > "$dir.log" 2>&1
    fi
}

declare -A REFS
for src in humanoid ant; do
    evolve "$src" "$OUT/source-$src" 100
    tier=core
    if ! "$SDKRE" kb push-all --kb "$OUT/source-$src/kb.json" --repo "$REG/bench/$src" --min-tier core --json > "$OUT/pushed-$src.json" 2> "$OUT/pushed-$src.err"; then
        tier=auxiliary
        "$SDKRE" kb push-all --kb "$OUT/source-$src/kb.json" --repo "$REG/bench/$src" --min-tier auxiliary --json > "$OUT/pushed-$src.json"
    fi
    echo "source $src: $(python3 -c "import json,sys; print(len(json.load(open(sys.argv[1]))))" "$OUT/pushed-$src.json") unit(s) of tier $tier or better pushed"
    REFS[$src]=$(python3 -c "import json,sys; print(' '.join('--kb-from ' + p['reference'] for p in json.load(open(sys.argv[1]))))" "$OUT/pushed-$src.json")
done

for pair in "ant humanoid" "humanoid ant"; do
    set -- $pair
    target=$1 src=$2
    for seed in $(seq 1 "$SEEDS"); do
        evolve "$target" "$OUT/$target-empty-$seed" "$seed"
        # Units the target lacks fields for are refused by the transfer; keep those that fit.
        fit=()
        for r in ${REFS[$src]}; do
            [ "$r" = "--kb-from" ] && continue
            if "$SDKRE" kb pull "$r" --kb "$OUT/probe-$target.json" --task "$target" --transfer --out "$OUT/probe-units" > /dev/null 2>> "$OUT/unfit-$target.log"; then
                fit+=(--kb-from "$r")
            fi
        done
        evolve "$target" "$OUT/$target-from-$src-$seed" "$seed" "${fit[@]}"
    done
done

python3 - "$OUT" "$SEEDS" <<'EOF'
import json, sys, statistics as st
out, seeds = sys.argv[1], int(sys.argv[2])
res = {}
for target, src in (("ant", "humanoid"), ("humanoid", "ant")):
    for arm in ("empty", f"from-{src}"):
        best, first = [], []
        for s in range(1, seeds + 1):
            d = f"{out}/{target}-{arm}-{s}"
            summ = json.load(open(f"{d}/summary.json"))
            best.append(summ["best_tps"])
            it1 = json.load(open(f"{d}/iter_01/record.json"))
            first.append(it1["best_tps"])
        res[f"{target} {arm}"] = {"best": best, "iteration_1": first}
        sd = st.stdev(best) if len(best) > 1 else 0.0
        print(f"{target:9} {arm:14} best TPS {st.mean(best):8.3f} ± {sd:6.3f}  iteration 1 {st.mean(first):8.3f}  per seed {best}")
json.dump(res, open(f"{out}/transfer.json", "w"), indent=1)
EOF
