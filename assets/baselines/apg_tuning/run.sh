# Brax APG's learning rate, decay, gradient window and batch on the MJX POE task, seed 0, one setting
# per process, two processes side by side, each pinned to one core of the 2-core CPU (issue 15: "give
# Brax a fair shot ... the tuning tried written down"). Run from the repository root with the Brax
# environment (docs/baselines.md, "Installing Brax"): PY=/path/to/python bash assets/baselines/apg_tuning/run.sh
set -u
PY=${PY:-python}; D=assets/baselines/apg_tuning; B=${BUDGET:-600}
one() {  # name core args...
  local name=$1 core=$2; shift 2
  [ -f $D/$name.json ] && return 0
  taskset -c $core $PY scripts/compare_brax.py --only apg --seed ${SEED:-0} --budget-s $B --no-progress \
      --out $D/$name.json "$@" > ${LOGS:-/tmp}/apg_$name.log 2>&1  # the logs held only import warnings
}
(one lr1e-2 0 --apg-lr 1e-2; one nodecay 0 --apg-decay 1.0; one envs1000 0 --apg-envs 1000) &
(one lr1e-3_nodecay 1 --apg-lr 1e-3 --apg-decay 1.0; one horizon30 1 --apg-horizon 30; one lr1e-2_decay0.9995 1 --apg-lr 1e-2 --apg-decay 0.9995) &
wait
