# A screen of Brax PPO settings on POE (MGU, the analytic body: the same task and dynamics as the MJX body's,
# cheaper to step), seed 0, PPO only, each run pinned to one core of the 2-core CPU, two side by side.
# Run from the repository root with the Brax environment: PY=/path/to/python bash assets/baselines/ppo_tuning/run.sh
set -u
PY=${PY:-python}
D=assets/baselines/ppo_tuning
C="scripts/compare_brax.py --only ppo --body analytic --seed 0 --budget-s 480 --ppo-steps 20000000 --no-progress"
run() { # core name settings...
  local core=$1 name=$2; shift 2
  [ -f $D/$name.json ] || taskset -c $core $PY $C "$@" --out $D/$name.json > /dev/null 2>&1
}
run 0 defaults &
run 1 unroll30_entropy1e-3_discount0.99 --ppo-unroll 30 --ppo-entropy 1e-3 --ppo-discount 0.99 --ppo-minibatches 8 --ppo-batch 256 &
wait
run 0 lr1e-3_entropy1e-3 --ppo-lr 1e-3 --ppo-entropy 1e-3 &
run 1 unroll30_discount1 --ppo-unroll 30 --ppo-discount 1.0 &
wait
