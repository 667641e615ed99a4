#!/usr/bin/env bash
# `make robot-check`: the robot-PC install from a clean clone of HEAD (--worktree: the working
# tree's hardware/ and robot/), alone in a fresh venv.
# Builds robot/ (the hardware package only), checks that `pip list` is exactly the allowed set
# and runs `mjx-reach-robot run` there against its own `mjx-reach-robot emulate`.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-python3}"
tmp="$(mktemp -d)"
emu_pid=""
cleanup() { [ -n "$emu_pid" ] && kill "$emu_pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT

if [ "${1:-}" = "--worktree" ]; then  # the working tree's files instead of HEAD's
  mkdir "$tmp/src" && (cd "$root" && tar -c --exclude=__pycache__ hardware robot) | tar -x -C "$tmp/src"
else
  git clone -q "$root" "$tmp/src"
fi
"$python" -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install -q --disable-pip-version-check "$tmp/src/robot"

# What the venv brings itself (pip; setuptools before Python 3.12) does not count.
allowed="dynamixel-sdk mjx-reach-robot numpy pyserial"
got="$("$tmp/venv/bin/pip" list --disable-pip-version-check --format=freeze \
  | cut -d= -f1 | tr 'A-Z_' 'a-z-' | grep -v -x -E 'pip|setuptools|wheel' | sort | tr '\n' ' ' \
  | sed 's/ $//')"
echo "installed besides pip/setuptools: $got"
[ "$got" = "$allowed" ] || { echo "robot-check: expected exactly: $allowed" >&2; exit 1; }

cd "$tmp"  # nothing of the checkout on sys.path: only the installed wheel
"$tmp/venv/bin/python" - <<'PY'
import numpy as np
from hardware.policy import save_policy
rng = np.random.default_rng(0)
layers = [(rng.normal(0, 0.3, (15, 16)), np.zeros(16)), (rng.normal(0, 0.3, (16, 6)), np.zeros(6))]
meta = {"activation": "tanh", "squash": "tanh", "obs_layout": "goal", "algorithm": "check",
        "obs_norm": {"enabled": False, "eps": 1e-8, "clip": 10.0},
        "env": {"name": "WidowxReach-Fixed-v0", "goal": "fixed", "episode_length": 5}}
save_policy("policy.npz", layers, np.zeros(15), np.ones(15), meta)
PY
"$tmp/venv/bin/mjx-reach-robot" emulate > emu.out 2> emu.err &
emu_pid=$!
for _ in $(seq 100); do [ -s emu.out ] && break; sleep 0.1; done
port="$(head -n1 emu.out)"
# generous bus timing: a pty on a loaded machine delays requests by hundreds of ms
printf '[bus]\nlatency_timer_ms = 300.0\nretries = 1\n[control]\nrate_hz = 0.5\n' > robot.toml
"$tmp/venv/bin/mjx-reach-robot" run policy.npz --config robot.toml --port "$port" --goal fixed \
  --episodes 1 --log log
test -s log/metrics.json
echo "robot-check: ok (mjx-reach-robot ran against the emulator from the robot-only install)"
