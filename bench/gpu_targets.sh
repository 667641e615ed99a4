#!/usr/bin/env bash
# Issue 32's GPU targets on one lent-GPU call (under 600 s), each part time-boxed and saving what
# it measured as it goes: PPO against Brax PPO, PPO seed scaling and time to SR@5 >= 0.95
# (bench/ppo.py), the HER agents' time to SR@5 >= 0.95 on Env2 (bench/offpolicy.py), 10 seeds
# against 1 for every JAX algorithm (bench/seed_scaling.py). Everything lands under $OUT.
#
#   run(command="bash bench/gpu_targets.sh", carry=[".whl"])
set -uo pipefail
cd "$(dirname "$0")/.."
source bench/device_setup.sh || exit 1
OUT="${OUT:-runs/gpu_out}"
mkdir -p "$OUT"
PPO_S="${PPO_S:-170}"
HER_S="${HER_S:-150}"
SEEDS_S="${SEEDS_S:-170}"
date -u +"start %H:%M:%S"
timeout --signal=INT "$PPO_S" python bench/ppo.py --limit 60 --skip sweep --out "$OUT/ppo.json" \
  >"$OUT/ppo.log" 2>&1
date -u +"ppo done %H:%M:%S"
timeout --signal=INT "$HER_S" python bench/offpolicy.py --algos sac_her td3_her --skip-brax \
  --chunks 2 --time-limit 60 --out "$OUT/offpolicy" >"$OUT/offpolicy.log" 2>&1
date -u +"offpolicy done %H:%M:%S"
timeout --signal=INT "$SEEDS_S" python bench/seed_scaling.py --seeds 10 --chunks 2 --repeats 1 \
  --algos ppo sac_her td3_her trpo a2c acktr sac td3 ddpg --out "$OUT/seed_scaling.json" \
  >"$OUT/seed_scaling.log" 2>&1
date -u +"end %H:%M:%S"
tail -n 5 "$OUT"/*.log
