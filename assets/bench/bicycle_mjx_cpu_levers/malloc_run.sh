# from the repository root; OUTDIR: a scratch folder
OUTDIR=${OUTDIR:-/tmp/bike_malloc}; mkdir -p $OUTDIR
for r in 1 2 3; do
 for m in huge-pages default; do
  python scripts/bench.py --only bicycle --bicycle-bodies mjx-randlov --bicycle-batches 32,100 --bicycle-steps 200 \
    --compile-cache $OUTDIR/cache --malloc $m --note "round $r" --out $OUTDIR/r${r}_$m.json > $OUTDIR/r${r}_$m.log 2>&1
  python -c "import json,sys; d=json.load(open(sys.argv[1])); [print(sys.argv[1].split('/')[-1], r['body'], r['batch'], '%.4g %.4g %.3f'%(r['control_steps_per_s_forward'], r['control_steps_per_s_grad'], r['grad_over_forward'])) for r in d['bicycle']]" $OUTDIR/r${r}_$m.json
 done
done
