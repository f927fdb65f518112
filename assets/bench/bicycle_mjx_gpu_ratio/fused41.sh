# Call 14 (2026-12-25, fifth session): MJX's dense Cholesky factorisations and solves written out entry by entry
# (variant fused of ../bicycle_mjx_cse/variant.py; ../bicycle_mjx_cpu_levers/small_linalg.py) against the committed
# rollout (chol) at 10,000 rides x 300 control steps on mjx-randlov, and fused on mjx-benchmark: three compile-only
# processes side by side on the CPU, then each row timed alone, chol between the fused rows. Run from the
# repository root with the wheels in the ignored .whl/:
# [CLIM=s] [TLIM=s] bash assets/bench/bicycle_mjx_gpu_ratio/fused41.sh
source assets/bench/bicycle_mjx_gpu_ratio/device_setup.sh
at() { echo "  at $(( $(date +%s) - t0 )) s"; (cd $L && tar czf $OUT/logs.tgz *); }
show() { python3 -c "import json; r=json.load(open('$1')); print('$2', r['batch'], '%.4g %.4g %.3f' % (r['control_steps_per_s_forward'], r['control_steps_per_s_grad'], r['grad_over_forward']), 'wall %.0f' % r['wall_s'], 'peak', r.get('peak_bytes_in_use'))" || tail -n 3 $3; }
ROWS="fused:mjx-randlov chol:mjx-randlov fused:mjx-benchmark"
for r in $ROWS; do
  IFS=: read v b <<< "$r"
  timeout ${CLIM:-330} python3 $V $v $b $B $S $L/compile_${v}_$b.json compile /tmp/cache_${v}_$b > $L/clog_${v}_$b.txt 2>&1 &
done
wait; echo "compiled"; at
k=0
for r in $ROWS fused:mjx-randlov; do
  IFS=: read v b <<< "$r"; k=$((k + 1))
  [ $(( $(date +%s) - t0 )) -lt ${TLIM:-470} ] || break
  [ -s $L/compile_${v}_$b.json ] || { echo "$v $b did not compile: $(tail -c 300 $L/clog_${v}_$b.txt)"; continue; }
  timeout 90 python3 $V $v $b $B $S $L/time${k}_${v}_$b.json time /tmp/cache_${v}_$b > $L/tlog${k}_${v}_$b.txt 2>&1
  show $L/time${k}_${v}_$b.json "$k $v $b" $L/tlog${k}_${v}_$b.txt; at
done
