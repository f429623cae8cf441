#!/usr/bin/env bash
# The Python venv of the tests that need Python (target/pyvenv), from PyPI and this checkout:
# the sdkre package built from host/python (maturin), Gymnasium with its MuJoCo environments,
# numpy, pytest and TensorBoard's reader. The Gymnasium task tests run their environments and
# trainer commands in it (`cargo test --release --test e2e -- --ignored gymnasium::`), the
# package's pytest suite and the TensorBoard check run in it; .ci/run runs this first.
# The registry packages are installed once; the sdkre package is rebuilt on every run.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/pyvenv
if ! { [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "import gymnasium, mujoco, numpy, pytest, tensorboard" 2>/dev/null; }; then
    rm -rf "$venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "gymnasium[mujoco]>=1.1" numpy pytest tensorboard
fi
"$venv/bin/pip" install -q --force-reinstall --no-deps ./host/python
"$venv/bin/python" -c "import sdkre, gymnasium, mujoco; print('pyvenv: sdkre', sdkre.__version__, 'gymnasium', gymnasium.__version__, 'mujoco', mujoco.__version__)"
