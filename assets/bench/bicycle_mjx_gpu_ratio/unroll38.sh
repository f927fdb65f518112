# Call 8: the committed rollout (V0) against two control steps per loop iteration (unroll2) at 10,000 rides
# x 300 steps, and the device profile of V0 (profile38.py). V0 compiles faster: it is timed and profiled
# while unroll2 still compiles on the CPU, and timed again after unroll2, alone. Run from the repository root
# with the wheels in the ignored .whl/: [ULIM=s] [VLIM=s] [PROFILE=0] bash assets/bench/bicycle_mjx_gpu_ratio/unroll38.sh
source assets/bench/bicycle_mjx_gpu_ratio/device_setup.sh
at() { echo "  at $(( $(date +%s) - t0 )) s"; (cd $L && tar czf $OUT/logs.tgz *); }
show() { python3 -c "import json; r=json.load(open('$1')); print('$2', r['batch'], '%.4g %.4g %.3f' % (r['control_steps_per_s_forward'], r['control_steps_per_s_grad'], r['grad_over_forward']), 'wall %.0f' % r['wall_s'], 'peak', r.get('peak_bytes_in_use'))" || tail -n 3 $3; }
timeout ${ULIM:-470} python3 $V unroll2 mjx-benchmark $B $S $L/compile_unroll2.json compile /tmp/cache_unroll2 > $L/clog_unroll2.txt 2>&1 &
U=$!
timeout 300 python3 $V V0 mjx-benchmark $B $S $L/compile_V0.json compile /tmp/cache_V0 > $L/clog_V0.txt 2>&1
echo "V0 compiled"; at
timeout 100 python3 $V V0 mjx-benchmark $B $S $L/time_V0_beside.json time /tmp/cache_V0 > $L/tlog_V0_beside.txt 2>&1
show $L/time_V0_beside.json "V0 (unroll2 compiling beside)" $L/tlog_V0_beside.txt; at
[ "${PROFILE:-1}" = 1 ] && { timeout 150 python3 $P mjx-benchmark $B $S $L/profile_$B.json /tmp/cache_V0 > $L/plog_$B.txt 2>&1; tail -n 8 $L/plog_$B.txt; at; }
wait $U; echo "unroll2 compiled: $(cat $L/compile_unroll2.json 2>/dev/null | head -c 400)"; at
timeout 110 python3 $V unroll2 mjx-benchmark $B $S $L/time_unroll2.json time /tmp/cache_unroll2 > $L/tlog_unroll2.txt 2>&1
show $L/time_unroll2.json unroll2 $L/tlog_unroll2.txt; at
[ $(( $(date +%s) - t0 )) -lt ${VLIM:-500} ] && { timeout 90 python3 $V V0 mjx-benchmark $B $S $L/time_V0.json time /tmp/cache_V0 > $L/tlog_V0.txt 2>&1; show $L/time_V0.json "V0 (alone)" $L/tlog_V0.txt; at; }
