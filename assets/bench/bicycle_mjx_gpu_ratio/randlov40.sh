# Call 11: at 10,000 rides x 300 control steps, mjx-randlov with the committed rollout (chol) against chol with two
# control steps per loop iteration (cholu2), and mjx-benchmark's chol row in the same call: four compile-only
# processes side by side on the CPU, then each row timed alone, randlov chol first and last. Run from the
# repository root with the wheels in the ignored .whl/:
# [CLIM=s] [TLIM=s] bash assets/bench/bicycle_mjx_gpu_ratio/randlov40.sh
source assets/bench/bicycle_mjx_gpu_ratio/device_setup.sh
at() { echo "  at $(( $(date +%s) - t0 )) s"; (cd $L && tar czf $OUT/logs.tgz *); }
show() { python3 -c "import json; r=json.load(open('$1')); print('$2', r['batch'], '%.4g %.4g %.3f' % (r['control_steps_per_s_forward'], r['control_steps_per_s_grad'], r['grad_over_forward']), 'wall %.0f' % r['wall_s'], 'peak', r.get('peak_bytes_in_use'))" || tail -n 3 $3; }
for vb in chol:mjx-randlov cholu2:mjx-randlov chol:mjx-benchmark; do
  v=${vb%%:*}; b=${vb#*:}
  timeout ${CLIM:-300} python3 $V $v $b $B $S $L/compile_${v}_$b.json compile /tmp/cache_${v}_$b > $L/clog_${v}_$b.txt 2>&1 &
done
wait; echo "compiled"; at
n=0
for vb in chol:mjx-randlov cholu2:mjx-randlov chol:mjx-benchmark chol:mjx-randlov; do
  v=${vb%%:*}; b=${vb#*:}; n=$((n + 1))
  [ $(( $(date +%s) - t0 )) -lt ${TLIM:-420} ] || break
  timeout 90 python3 $V $v $b $B $S $L/time${n}_${v}_$b.json time /tmp/cache_${v}_$b > $L/tlog${n}_${v}_$b.txt 2>&1
  show $L/time${n}_${v}_$b.json "$n $v $b" $L/tlog${n}_${v}_$b.txt; at
done
