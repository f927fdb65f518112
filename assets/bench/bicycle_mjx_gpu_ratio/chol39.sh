# Call 9: the committed rollout (V0) against a remat policy that keeps the step's linear algebra (variant.py
# chol: the outputs of the Cholesky factorisations and triangular solves saved for the backward pass instead of
# recomputed), 300 control steps. Four compile-only processes side by side on the CPU (V0 at 10,000 rides,
# chol at 10,000, 1,000 and 100), then each row timed alone: chol and V0 at 10,000, chol at 1,000 and 100,
# chol at 10,000 again while time is left. Run from the repository root with the wheels in the ignored .whl/:
# [CLIM=s] [TLIM=s] bash assets/bench/bicycle_mjx_gpu_ratio/chol39.sh
source assets/bench/bicycle_mjx_gpu_ratio/device_setup.sh
at() { echo "  at $(( $(date +%s) - t0 )) s"; (cd $L && tar czf $OUT/logs.tgz *); }
show() { python3 -c "import json; r=json.load(open('$1')); print('$2', r['batch'], '%.4g %.4g %.3f' % (r['control_steps_per_s_forward'], r['control_steps_per_s_grad'], r['grad_over_forward']), 'wall %.0f' % r['wall_s'], 'peak', r.get('peak_bytes_in_use'))" || tail -n 3 $3; }
for r in V0:10000 chol:10000 chol:1000 chol:100; do
  v=${r%:*}; b=${r#*:}
  timeout ${CLIM:-300} python3 $V $v mjx-benchmark $b $S $L/compile_${v}_$b.json compile /tmp/cache_${v}_$b > $L/clog_${v}_$b.txt 2>&1 &
done
wait; echo "compiled"; at
n=0
for r in chol:10000 V0:10000 chol:1000 chol:100 chol:10000; do
  v=${r%:*}; b=${r#*:}; n=$((n + 1))
  [ $(( $(date +%s) - t0 )) -lt ${TLIM:-480} ] || break
  timeout 100 python3 $V $v mjx-benchmark $b $S $L/time${n}_${v}_$b.json time /tmp/cache_${v}_$b > $L/tlog${n}_${v}_$b.txt 2>&1
  show $L/time${n}_${v}_$b.json "$n $v" $L/tlog${n}_${v}_$b.txt; at
done
