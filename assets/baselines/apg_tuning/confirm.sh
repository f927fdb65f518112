# The tuning's best setting (one-episode gradient windows, --apg-horizon 30) against BPTT, seeds 0-2, each
# run pinned to one core of the 2-core CPU with the other core idle, one after the other. (Run two side by
# side, as the comparison's earlier three-seed rows were, BPTT's compile took twice as long in one try on
# this host: its two vCPUs share more than they seem to; docs/baselines.md.) Run from the repository root
# with the Brax environment: PY=/path/to/python bash assets/baselines/apg_tuning/confirm.sh
set -u
PY=${PY:-python}
for s in 0 1 2; do
  out=assets/baselines/compare_brax_cpu_avx512_h30_seed$s.json
  [ -f $out ] || taskset -c 0 $PY scripts/compare_brax.py --only bptt,apg --budget-s 1800 --seed $s \
      --apg-horizon 30 --no-progress --out $out
done
