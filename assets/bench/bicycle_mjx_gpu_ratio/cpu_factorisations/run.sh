# The MJX bicycle's gradient on the 2-core CPU, V0 against chol (variant.py), 100 rides x 100 steps: the two
# compiles side by side (one core each), then two timed rounds, V0 first and then chol first.
cd "$(git rev-parse --show-toplevel)"  # it ran with O=/work/exp/cpuchol (outside the repository), before rollout.keep_factorisations existed
V=assets/bench/bicycle_mjx_cse/variant.py; O=${O:-assets/bench/bicycle_mjx_gpu_ratio/cpu_factorisations}
taskset -c 0 python $V V0 mjx-benchmark 100 100 $O/compile_V0.json compile $O/cache_V0 > $O/clog_V0.txt 2>&1 &
taskset -c 1 python $V chol mjx-benchmark 100 100 $O/compile_chol.json compile $O/cache_chol > $O/clog_chol.txt 2>&1 &
wait
for r in 1 2; do
  for v in V0 chol; do [ $r = 2 ] && v=$([ $v = V0 ] && echo chol || echo V0)
    python $V $v mjx-benchmark 100 100 $O/round${r}_$v.json time $O/cache_$v > $O/tlog_r${r}_$v.txt 2>&1; done
done
echo done > $O/DONE
