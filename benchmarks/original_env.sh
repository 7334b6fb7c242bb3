#!/usr/bin/env bash
# Builds the original framework's environment for benchmarks/original_framework.py:
# a Python 3.11 virtual environment with gym 0.17.3, numpy < 2, pybullet 3.2.7 (the
# version in qdmod's environment) and gym-rem (github.com/nordmoen/gym-rem, the code of
# the paper, installed from source at the commit below). Idempotent: what is there is
# kept, what is missing is made. CI never runs it.
#
#   bash benchmarks/original_env.sh [ENV_DIR]        (default /work/orig-env)
#
# Environment variables:
#   PYTHON       the Python 3.11 to make the venv with (default python3.11)
#   GYM_REM_SRC  where gym-rem's source comes from: a git directory (a clone or a bare
#                mirror) holding GYM_REM_COMMIT, or a folder with its setup.py;
#                default /work/.mirror/nordmoen+gym-rem/repo when it exists, otherwise
#                a fresh clone from GitHub
#
# Why it is built this way (found on 2026-12, Python 3.11.7, pip 23.2.1):
# * gym 0.17.3 (the paper's era; gym-rem asks for gym>=0.17) still builds from its sdist
#   on Python 3.11 and pulls cloudpickle 1.6, pyglet 1.5.0 and scipy; no newer gym needed.
# * numpy < 2: gym 0.17.3 predates numpy 2 (1.26.4 is installed).
# * gym-rem's setup.py lists no packages, and the folder holds both gym_rem/ and assets/;
#   setuptools >= 61 refuses that flat layout ("Multiple top-level packages discovered"),
#   so it is installed editable (its code finds assets/ next to gym_rem/ through
#   __file__, which a regular install would break) with setuptools < 61 and no build
#   isolation, as `setup.py develop`.
# * --no-deps for gym-rem: its requirements (gym, numpy, pybullet) are pinned above.
set -euo pipefail

ENV_DIR=${1:-/work/orig-env}
PYTHON=${PYTHON:-python3.11}
GYM_REM_COMMIT=d054b26576e88f02ecf7f5e35ab09af3ec81e370  # "Prepare for publication", 2020-11-20
MIRROR=/work/.mirror/nordmoen+gym-rem/repo
GYM_REM_SRC=${GYM_REM_SRC:-}
if [ -z "$GYM_REM_SRC" ] && [ -d "$MIRROR" ]; then
    GYM_REM_SRC=$MIRROR
fi

mkdir -p "$ENV_DIR"
VENV=$ENV_DIR/venv
if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip install --disable-pip-version-check -q)
"${PIP[@]}" "gym==0.17.3" "numpy<2" "pybullet==3.2.7" "setuptools<61" wheel

SRC=$ENV_DIR/gym-rem
if [ ! -f "$SRC/setup.py" ]; then
    rm -rf "$SRC"
    mkdir -p "$SRC"
    if [ -n "$GYM_REM_SRC" ] && [ -f "$GYM_REM_SRC/setup.py" ]; then
        cp -R "$GYM_REM_SRC"/. "$SRC"/
    else
        GIT_DIR_SRC=$GYM_REM_SRC
        if [ -z "$GIT_DIR_SRC" ]; then
            GIT_DIR_SRC=$ENV_DIR/gym-rem.git
            [ -d "$GIT_DIR_SRC" ] || git clone --bare -q https://github.com/nordmoen/gym-rem "$GIT_DIR_SRC"
        elif [ -d "$GIT_DIR_SRC/.git" ]; then
            GIT_DIR_SRC=$GIT_DIR_SRC/.git
        fi
        git --git-dir="$GIT_DIR_SRC" archive "$GYM_REM_COMMIT" | tar -x -C "$SRC"
        echo "$GYM_REM_COMMIT" > "$SRC/COMMIT"
    fi
fi

if ! "$VENV/bin/python" -c "import gym_rem" 2>/dev/null; then
    "${PIP[@]}" --no-deps --no-build-isolation -e "$SRC"
fi

# Smoke test: a Rect and a Servo built and stepped by gym-rem.
(cd "$ENV_DIR" && "$VENV/bin/python" - <<'EOF' 2>/dev/null | tail -n 1
import gym, numpy as np, pybullet
from gym_rem.envs import Env3D
from gym_rem.morph.three import Rect, Servo
env = Env3D()
robot = Rect()
robot += Servo()
env.reset(morphology=robot)
for _ in range(10):
    env.step(np.zeros(1))
print(f"gym-rem ready: gym {gym.__version__}, numpy {np.__version__}, "
      f"pybullet API {pybullet.getAPIVersion()}")
EOF
)
