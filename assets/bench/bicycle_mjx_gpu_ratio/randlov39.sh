# Call 10: mjx-randlov with the committed rollout (variant.py chol = remat keeping the factorisations), 300 control
# steps at 100, 1,000 and 10,000 rides: three compile-only processes side by side on the CPU, then each row timed
# alone. Run from the repository root with the wheels in the ignored .whl/:
# [CLIM=s] [TLIM=s] bash assets/bench/bicycle_mjx_gpu_ratio/randlov39.sh
source assets/bench/bicycle_mjx_gpu_ratio/device_setup.sh
at() { echo "  at $(( $(date +%s) - t0 )) s"; (cd $L && tar czf $OUT/logs.tgz *); }
show() { python3 -c "import json; r=json.load(open('$1')); print('$2', r['batch'], '%.4g %.4g %.3f' % (r['control_steps_per_s_forward'], r['control_steps_per_s_grad'], r['grad_over_forward']), 'wall %.0f' % r['wall_s'], 'peak', r.get('peak_bytes_in_use'))" || tail -n 3 $3; }
for b in 100 1000 10000; do
  timeout ${CLIM:-200} python3 $V chol mjx-randlov $b $S $L/compile_chol_$b.json compile /tmp/cache_$b > $L/clog_chol_$b.txt 2>&1 &
done
wait; echo "compiled"; at
n=0
for b in 10000 1000 100; do
  n=$((n + 1))
  [ $(( $(date +%s) - t0 )) -lt ${TLIM:-330} ] || break
  timeout 80 python3 $V chol mjx-randlov $b $S $L/time${n}_chol_$b.json time /tmp/cache_$b > $L/tlog${n}_chol_$b.txt 2>&1
  show $L/time${n}_chol_$b.json "$n chol mjx-randlov" $L/tlog${n}_chol_$b.txt; at
done
