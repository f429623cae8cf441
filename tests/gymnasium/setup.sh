#!/usr/bin/env bash
# A venv with Gymnasium and its MuJoCo environments for the Gymnasium tests
# (`cargo test --release --test e2e -- --ignored gymnasium::`, run by .ci/run): target/gymvenv,
# from PyPI. Idempotent: an existing venv that imports both is kept.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=target/gymvenv
if [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "import gymnasium, mujoco, numpy" 2>/dev/null; then
    echo "gymnasium: $venv is ready"
    exit 0
fi
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/pip" install -q "gymnasium[mujoco]>=1.1" numpy
"$venv/bin/python" -c "import gymnasium, mujoco; print('gymnasium', gymnasium.__version__, 'mujoco', mujoco.__version__)"
