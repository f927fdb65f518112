# from the repository root; OUTDIR: a scratch folder
OUTDIR=${OUTDIR:-/tmp/bike_jacobian}; mkdir -p $OUTDIR
for r in 1 2 3; do
 for m in sparse dense; do
  GLIBC_TUNABLES=glibc.malloc.hugetlb=1 python assets/bench/bicycle_mjx_cpu_levers/jacobian_row.py $m mjx-randlov 32 200 $OUTDIR/r${r}_$m.json $OUTDIR/cache > $OUTDIR/r${r}_$m.log 2>&1
  python -c "import json,sys; r=json.load(open(sys.argv[1])); print(sys.argv[1].split('/')[-1], r['body'], r['batch'], '%.4g %.4g %.3f'%(r['control_steps_per_s_forward'], r['control_steps_per_s_grad'], r['grad_over_forward']), round(r['wall_s']))" $OUTDIR/r${r}_$m.json
 done
done
