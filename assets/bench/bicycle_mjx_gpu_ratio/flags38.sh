# Call 7: the committed rollout at 10,000 rides x 300 steps under XLA flags (F0 none ... F4), then the
# device profile of its forward and gradient at 10,000 and 1,000 rides (profile38.py). Run from the
# repository root with the wheels in the ignored .whl/: TLIM=... bash assets/bench/bicycle_mjx_gpu_ratio/flags38.sh
source assets/bench/bicycle_mjx_gpu_ratio/device_setup.sh
declare -A F=( [F0]="" [F1]="--xla_gpu_graph_min_graph_size=1" [F2]="--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL"
  [F3]="--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL --xla_gpu_graph_min_graph_size=1"
  [F4]="--xla_gpu_enable_while_loop_double_buffering=true" )
ROWS=${ROWS:-"F0 F2 F3 F1 F4"}
for v in $ROWS; do
  XLA_FLAGS="${F[$v]}" timeout ${CLIM:-260} python3 $V V0 mjx-benchmark $B $S $L/compile_$v.json compile /tmp/cache_$v > $L/clog_$v.txt 2>&1 &
done
timeout ${CLIM:-260} python3 $V V0 mjx-benchmark 1000 $S $L/compile_F0_1000.json compile /tmp/cache_F0 > $L/clog_F0_1000.txt 2>&1 &
wait
echo "compiled at $(( $(date +%s) - t0 )) s"; ls $L
for v in $ROWS; do
  [ $(( $(date +%s) - t0 )) -gt ${TLIM:-420} ] && { echo "no time for $v"; continue; }
  [ -f $L/compile_$v.json ] || { echo "$v not compiled"; tail -n 3 $L/clog_$v.txt; continue; }
  XLA_FLAGS="${F[$v]}" timeout 90 python3 $V V0 mjx-benchmark $B $S $L/time_$v.json time /tmp/cache_$v > $L/tlog_$v.txt 2>&1
  if [ -f $L/time_$v.json ]; then python3 - $L/time_$v.json "$v" "${F[$v]}" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); r["xla_flags"] = sys.argv[3]; r["flag_variant"] = sys.argv[2]
json.dump(r, open(sys.argv[1], "w"), indent=1)
print(sys.argv[2], repr(sys.argv[3]), r["batch"], "%.4g %.4g %.3f" % (r["control_steps_per_s_forward"], r["control_steps_per_s_grad"], r["grad_over_forward"]), "wall %.0f" % r["wall_s"], "peak", r.get("peak_bytes_in_use"))
PY
  else echo "$v failed"; tail -n 3 $L/tlog_$v.txt; fi
  echo "  at $(( $(date +%s) - t0 )) s"; (cd $L && tar czf $OUT/logs.tgz *.json *.txt)
done
for b in 10000 1000; do
  [ $(( $(date +%s) - t0 )) -gt ${PLIM:-500} ] && { echo "no time for the profile at $b"; continue; }
  timeout 80 python3 $P mjx-benchmark $b $S $L/profile_$b.json /tmp/cache_F0 > $L/plog_$b.txt 2>&1; tail -n 12 $L/plog_$b.txt
  echo "  at $(( $(date +%s) - t0 )) s"
done
cd $L && tar czf $OUT/logs.tgz *.json *.txt
