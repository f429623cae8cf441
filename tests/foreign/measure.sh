#!/usr/bin/env bash
# Measures the foreign components of tests/foreign/build.sh against the Rust reward of the same
# formula, in one run on this machine (for BENCHMARKS.md): size, load time with an empty cache
# (Cranelift compiles the component) and with the cached machine code, time per call and fuel
# per env at 64, 1024 and 4096 envs. Usage: tests/foreign/measure.sh [path/to/sdkre]
set -euo pipefail
cd "$(dirname "$0")/../.."
SDKRE=${1:-target/release/sdkre}
OUT="${SDKRE_FOREIGN:-target/foreign}"
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
"$SDKRE" build guests/human/cart_pole.rs --task cart-pole -o "$TMP/rust.wasm" >/dev/null
now() { date +%s%N; }
field() { python3 -c "import json,sys; v=json.load(open(sys.argv[1])); print(v.get(sys.argv[2]))" "$@"; }
printf '%-22s %12s %10s %10s %9s %9s %9s %9s %9s %9s\n' component bytes cold_s cached_s \
    us@64 us@1024 us@4096 fuel@64 fuel@1024 fuel@4096
for c in "$TMP/rust.wasm" "$OUT/cart_pole_py.wasm" "$OUT/cart_pole_js.wasm"; do
    cache="$TMP/cache-$(basename "$c")"
    t0=$(now)
    SDKRE_CACHE="$cache" "$SDKRE" eval "$c" --task cart-pole --envs 1 --steps 1 --json >/dev/null
    t1=$(now)
    SDKRE_CACHE="$cache" "$SDKRE" eval "$c" --task cart-pole --envs 1 --steps 1 --json >/dev/null
    t2=$(now)
    us=() fuel=()
    for n in 64 1024 4096; do
        "$SDKRE" eval "$c" --task cart-pole --envs $n --steps 50 --fuel 1000000 --json >"$TMP/e.json"
        us+=("$(printf '%.1f' "$(field "$TMP/e.json" per_call_us)")")
        fuel+=("$(printf '%.0f' "$(field "$TMP/e.json" fuel_used_per_env)")")
    done
    printf '%-22s %12s %10.2f %10.2f %9s %9s %9s %9s %9s %9s\n' "$(basename "$c")" "$(stat -c %s "$c")" \
        "$(echo "scale=2; ($t1 - $t0) / 1000000000" | bc)" "$(echo "scale=2; ($t2 - $t1) / 1000000000" | bc)" \
        "${us[@]}" "${fuel[@]}"
done
