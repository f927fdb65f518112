set -u
BASE=/tmp/site:$PWD/.whl/site:$PWD
NOTE=${NOTE:-one GPU of the device tool, nothing else running on it}
PYTHONPATH=$BASE python3 scripts/bench.py --only imports --note "$NOTE; the machine's ml_dtypes" --out $OUT/imports_machine.json > /dev/null 2>$OUT/imports_err.txt
PYTHONPATH=/tmp/ml6:$BASE python3 scripts/bench.py --only imports --note "$NOTE; ml_dtypes 0.6.0 (the project's requirement)" --out $OUT/imports_ml_dtypes_0.6.0.json > /dev/null 2>>$OUT/imports_err.txt
python3 -c "
import json
for f in ['machine', 'ml_dtypes_0.6.0']:
    d = json.load(open('$OUT/imports_%s.json' % f))['imports']; print(f, d['versions'], {k: round(v, 3) for k, v in d['median_s'].items()})"
t0=$(date +%s); R=/tmp/rows; mkdir -p $R
G=hidden=64,memory_nodes=32,iterations=3000,eval_every=125,batch_size=1000,lr=0.02
b() { # label pythonpath seed
  [ $(( $(date +%s) - t0 )) -gt ${TTLIM:-240} ] && { echo "no time for $1"; return; }
  PYTHONPATH=$2 timeout 80 python3 scripts/bench.py --only time_to_target --ttt-cache cold,warm,warm --max-seconds 30 --bodies analytic --ttt-set $G --ttt-seeds $3 --note "$NOTE, no preallocation ($1)" --out $R/$1.json >/dev/null 2>$R/err_$1.txt || tail -n 3 $R/err_$1.txt
  [ -f $R/$1.json ] && python3 - $R/$1.json <<'PY'
import json, sys, os
for r in json.load(open(sys.argv[1]))["time_to_target"]:
    print(os.path.basename(sys.argv[1])[:-5], r["seed"], r["compile_cache"], r["iteration"], r["seconds"] and round(r["seconds"], 2), r["process_seconds"] and round(r["process_seconds"], 2))
PY
  echo "  at $(( $(date +%s) - t0 )) s"; (cd $R && tar czf $OUT/rows.tgz *.json *.txt 2>/dev/null)
}
for s in ${SEEDS:-0 1 2 3 4}; do b base_s$s $BASE $s; b ml6_s$s /tmp/ml6:$BASE $s; done
