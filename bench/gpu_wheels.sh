#!/usr/bin/env bash
# Download, on a machine with PyPI, the wheels the GPU machine lacks for the JAX path into .whl/.
#
# The GPU image already holds jax, jaxlib, flax, optax, numpy, scipy, absl-py, etils, orbax-checkpoint,
# tensorstore, pillow, jinja2, pyyaml, protobuf and packaging; absl-py and etils are carried anyway,
# pinned to the versions the CPU venv tests with, because mujoco-mjx 3.17 needs recent ones.
# optuna and its needs tune the study (mjx-reach study); gymnasium and SB3 give its SB3
# rows (the image's torch runs them). Left out on purpose: pybullet (a 100 MiB wheel: the study's
# PyBullet transfer rows are evaluated on the CPU machine from the policy files that come back),
# mujoco-studio and pyopengl (rendering only; mujoco imports without them), flask/flask-cors
# (brax.io.html only).
set -euo pipefail
cd "$(dirname "$0")/.."

WHEELS=(
  mujoco==4.0.1 mujoco-core==4.0.1 mujoco-mjx==3.17.0 brax==0.14.2
  trimesh==5.2.5 glfw==2.11.1 jaxopt==0.8.5 ml-collections==1.1.0 tensorboardX==2.6.5
  etils==1.15.0 absl-py==2.5.1
  optuna==5.1.0 alembic==1.20.1 colorlog==6.12.0 SQLAlchemy==2.1.10 Mako==1.4.3
  gymnasium==1.4.0 Farama-Notifications==0.0.6 stable_baselines3==2.9.2 sb3_contrib==2.9.2
)

grep -qxF /.whl/ .git/info/exclude 2>/dev/null || echo /.whl/ >>.git/info/exclude
mkdir -p .whl
rm -f .whl/*.whl  # one version of each, or the device-side install stops
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
  --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 --platform manylinux1_x86_64 \
  -d .whl "${WHEELS[@]}"

ls -1 .whl
echo "total: $(du -ch .whl/*.whl | tail -1 | cut -f1)"
