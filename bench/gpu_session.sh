#!/usr/bin/env bash
# One lent-GPU call (bench/README.md): the study (resumable, time-limited) and, with BENCH=1, the
# PPO and off-policy benchmarks; everything it made comes back in at most 8 files under $OUT.
#
#   run(command="bash bench/gpu_session.sh", carry=[".whl", "runs/study"])
#
# Environment: STUDY_S (seconds after which the study starts no new phase, default 300),
# STUDY_ARGS (more bench/benchmark_study.py flags), SB3=1 (the SB3 family at the same time on
# the CPU cores, JAX on CPU there), BENCH=1 (also bench/ppo.py and bench/offpolicy.py for
# td3/ddpg), BENCH_S (seconds for each of the two, default 120).
# A carried runs/study (what an earlier call sent back, unpacked) is resumed cell by cell; on a
# warm machine the checkpoints of a cut-off training are still there and it resumes mid-run.
set -uo pipefail
cd "$(dirname "$0")/.."
source bench/device_setup.sh || exit 1
OUT="${OUT:-runs/gpu_out}"
mkdir -p "$OUT" runs/study runs/bench
STUDY_S="${STUDY_S:-300}"
BENCH_S="${BENCH_S:-120}"
nproc
date -u +"start %H:%M:%S"

if [ "${SB3:-0}" = 1 ]; then
  CUDA_VISIBLE_DEVICES="" JAX_PLATFORMS=cpu timeout --signal=INT $((STUDY_S + 60)) \
    python bench/benchmark_study.py --no-report --families sb3 --time-limit "$STUDY_S" \
    --runs-dir runs/study >"$OUT/sb3.log" 2>&1 &
fi
# shellcheck disable=SC2086  # STUDY_ARGS is a list of flags
timeout --signal=INT $((STUDY_S + 90)) python bench/benchmark_study.py --no-report \
  --time-limit "$STUDY_S" --runs-dir runs/study ${STUDY_ARGS:-} 2>&1 | tee "$OUT/study.log"
date -u +"study done %H:%M:%S"
# the best seeds' position-mode rows of the finished cells (PyBullet rows: on the CPU machine)
# shellcheck disable=SC2086
timeout --signal=INT "${BEST_S:-60}" python bench/benchmark_study.py --no-report --best-only \
  --time-limit $((${BEST_S:-60} - 20)) --runs-dir runs/study ${STUDY_ARGS:-} 2>&1 | tail -5
wait  # the SB3 family

if [ "${BENCH:-0}" = 1 ]; then
  timeout --signal=INT "$BENCH_S" python bench/ppo.py --limit 30 --out "$OUT/ppo.json" 2>&1 |
    tee "$OUT/ppo.log" | grep -v "^\s*$" | tail -20
  timeout --signal=INT "$BENCH_S" python bench/offpolicy.py --algos td3 ddpg --skip-brax \
    --chunks 3 --time-limit 30 --out runs/bench/offpolicy 2>&1 | tail -20
  cp runs/bench/offpolicy/results.json "$OUT/offpolicy.json" 2>/dev/null
fi

# Finished cells without their checkpoints (the off-policy replay buffers are hundreds of MiB).
tar -czf "$OUT/study.tar.gz" --exclude=checkpoints --exclude='events.out.*' -C runs study
ls -la "$OUT"
cat runs/study/*/phases.jsonl 2>/dev/null | tail -60
date -u +"end %H:%M:%S"
