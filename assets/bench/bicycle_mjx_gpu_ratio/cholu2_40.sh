# Call 12: cholu2 (the committed rollout, chol, with two control steps per loop iteration) at 100, 1,000 and 10,000
# rides x 300 control steps on mjx-randlov, and at 10,000 on mjx-benchmark: four compile-only
# processes side by side on the CPU, then each row timed alone. Run from the
# repository root with the wheels in the ignored .whl/:
# [CLIM=s] [TLIM=s] bash assets/bench/bicycle_mjx_gpu_ratio/cholu2_40.sh
source assets/bench/bicycle_mjx_gpu_ratio/device_setup.sh
at() { echo "  at $(( $(date +%s) - t0 )) s"; (cd $L && tar czf $OUT/logs.tgz *); }
show() { python3 -c "import json; r=json.load(open('$1')); print('$2', r['batch'], '%.4g %.4g %.3f' % (r['control_steps_per_s_forward'], r['control_steps_per_s_grad'], r['grad_over_forward']), 'wall %.0f' % r['wall_s'], 'peak', r.get('peak_bytes_in_use'))" || tail -n 3 $3; }
for vbr in cholu2:mjx-randlov:10000 cholu2:mjx-randlov:1000 cholu2:mjx-randlov:100 cholu2:mjx-benchmark:10000; do
  IFS=: read v b r <<< "$vbr"
  timeout ${CLIM:-300} python3 $V $v $b $r $S $L/compile_${v}_${b}_$r.json compile /tmp/cache_${v}_${b}_$r > $L/clog_${v}_${b}_$r.txt 2>&1 &
done
wait; echo "compiled"; at
n=0
for vbr in cholu2:mjx-randlov:10000 cholu2:mjx-benchmark:10000 cholu2:mjx-randlov:1000 cholu2:mjx-randlov:100; do
  IFS=: read v b r <<< "$vbr"; n=$((n + 1))
  [ $(( $(date +%s) - t0 )) -lt ${TLIM:-420} ] || break
  timeout 90 python3 $V $v $b $r $S $L/time${n}_${v}_${b}_$r.json time /tmp/cache_${v}_${b}_$r > $L/tlog${n}_${v}_${b}_$r.txt 2>&1
  show $L/time${n}_${v}_${b}_$r.json "$n $v $b" $L/tlog${n}_${v}_${b}_$r.txt; at
done
