#!/usr/bin/env bash
# Builds the foreign-toolchain reward components the tests check against the Rust reward of the
# same formula (guests/human/cart_pole.rs), from the package registries:
#   Python      componentize-py 0.25.1 (PyPI), in a venv
#   JavaScript  componentize-qjs 0.5.0 (npm, QuickJS), in a local folder
# Idempotent: installs only what is missing, rebuilds a component only when its source changed.
# Outputs (under $SDKRE_FOREIGN, default target/foreign):
#   cart_pole_py.wasm        Python, --stub-wasi
#   cart_pole_js.wasm        JavaScript, --stub-wasi --sync
#   cart_pole_js_wasi.wasm   JavaScript built without --stub-wasi (sdkre must refuse it)
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT="${SDKRE_FOREIGN:-target/foreign}"
PY_VERSION=0.25.1
QJS_VERSION=0.5.0
SRC=guests/examples/foreign
mkdir -p "$OUT"
say() { echo "foreign: $*"; }

# ---------------------------------------------------------------- Python
if [ ! -x "$OUT/venv/bin/componentize-py" ] ||
    [ "$("$OUT/venv/bin/pip" show componentize-py 2>/dev/null | sed -n 's/^Version: //p')" != "$PY_VERSION" ]; then
    say "installing componentize-py $PY_VERSION"
    python3 -m venv "$OUT/venv"
    "$OUT/venv/bin/pip" install -q "componentize-py==$PY_VERSION"
fi

# ---------------------------------------------------------------- JavaScript
QJS="$OUT/node/node_modules/.bin/componentize-qjs"
if ! command -v npm >/dev/null 2>&1; then
    say "installing nodejs and npm (Debian)"
    if [ "$(id -u)" -eq 0 ]; then SUDO=; else SUDO=sudo; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends nodejs npm >/dev/null
fi
if [ ! -x "$QJS" ] || ! grep -q "\"version\": \"$QJS_VERSION\"" "$OUT/node/node_modules/componentize-qjs/package.json" 2>/dev/null; then
    say "installing componentize-qjs $QJS_VERSION"
    npm install -s --no-fund --no-audit --prefix "$OUT/node" "componentize-qjs@$QJS_VERSION"
fi

# ---------------------------------------------------------------- components
# $1 output, $2 source, rest: the build command.
build() {
    local out=$1 src=$2
    shift 2
    if [ -s "$out" ] && [ "$out" -nt "$src" ] && [ "$out" -nt wit/reward.wit ]; then
        say "$out is up to date"
        return
    fi
    local t0
    t0=$(date +%s%N)
    "$@" >"$out.log" 2>&1 || {
        cat "$out.log" >&2
        echo "foreign: building $out failed" >&2
        exit 1
    }
    say "built $out ($(stat -c %s "$out") bytes, $((($(date +%s%N) - t0) / 1000000)) ms)"
}
# componentize-py's global options (-d, -w) go before the subcommand.
build "$OUT/cart_pole_py.wasm" "$SRC/cart_pole.py" \
    env -u VIRTUAL_ENV "$OUT/venv/bin/componentize-py" -d wit -w reward componentize \
    -p "$SRC" cart_pole -o "$OUT/cart_pole_py.wasm" --stub-wasi
build "$OUT/cart_pole_js.wasm" "$SRC/cart_pole.js" \
    "$QJS" --wit wit --world reward --js "$SRC/cart_pole.js" --stub-wasi --sync -o "$OUT/cart_pole_js.wasm"
build "$OUT/cart_pole_js_wasi.wasm" "$SRC/cart_pole.js" \
    "$QJS" --wit wit --world reward --js "$SRC/cart_pole.js" --sync -o "$OUT/cart_pole_js_wasi.wasm"
rm -rf "$SRC/__pycache__"
say "ready in $OUT"
