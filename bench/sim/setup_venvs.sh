#!/usr/bin/env bash
# Creates the two pinned virtual environments bench/sim/sim_bench.py uses (idempotent):
#   build/venv-sim-py     mujoco 4.0.0 + PyOpenGL + PyAV + pyarrow (the datagen baseline; also runs sim_bench.py)
#   build/venv-sim-bench  gym-aloha 0.1.5 with dm_control / mujoco 3.x as its dependencies resolve (frozen)
# Usage: bash bench/sim/setup_venvs.sh [BUILD_DIR]   (default: build)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${1:-$root/build}"
here="$root/bench/sim"
make_venv() {  # make_venv DIR REQUIREMENTS
  if [ ! -x "$1/bin/python" ]; then python3 -m venv "$1"; fi
  "$1/bin/pip" install --quiet --disable-pip-version-check -r "$2"
}
make_venv "$build/venv-sim-py" "$here/requirements-sim-py.txt"
make_venv "$build/venv-sim-bench" "$here/requirements-gym-aloha.txt"
MUJOCO_GL=egl "$build/venv-sim-py/bin/python" -c "import mujoco, av; assert mujoco.__version__ == '4.0.0'; assert 'libsvtav1' in av.codecs_available"
MUJOCO_GL=egl "$build/venv-sim-bench/bin/python" -c "import gym_aloha, dm_control, mujoco; print('gym-aloha venv: mujoco', mujoco.__version__)"
echo "venvs ready: $build/venv-sim-py $build/venv-sim-bench"
