"""The store of traced programs on the MJX bicycle, on the CPU: `mbptt bicycle train --body mjx-randlov`
on a tiny run (2 iterations of 2 rides of 20 steps, validation on 2 rides), each mode with its own
compilation cache folder, cold then warm, the store off (MBPTT_PROGRAM_CACHE=off) then on. Records the
seconds from each process's launch to its end and the run's own train_time_s (from the trainer's start).

    python assets/bench/organism_fast/programs/bicycle_cpu.py OUT.json
"""
import json
import os
import subprocess
import sys
import tempfile
import time

ARGS = ["bicycle", "train", "--body", "mjx-randlov", "--iterations", "2", "--batch-size", "2", "--steps", "20",
        "--eval-every", "1", "--val-episodes", "2", "--seeds", "1", "--no-progress", "--json"]


def main():
    root = tempfile.mkdtemp(prefix="bicycle_cpu_")
    rows = []
    for store in ("off", "on"):
        for cache in ("cold", "warm"):
            out = os.path.join(root, f"run_{store}_{cache}")
            env = dict(os.environ, MBPTT_PROGRAM_CACHE=store)
            t = time.time()
            r = subprocess.run([sys.executable, "-m", "mbptt_mjx.cli", *ARGS, "--compile-cache",
                                os.path.join(root, f"cache_{store}"), "--out", out],
                               capture_output=True, text=True, env=env, check=True)
            m = json.loads(r.stdout)
            rows.append({"store": store, "compile_cache": cache, "process_seconds": time.time() - t,
                         "train_time_s": m["train_time_s"], "final_validation_reward": m["final_validation_reward"],
                         "load_average_1min": os.getloadavg()[0]})
            print(json.dumps(rows[-1]), flush=True)
    import jax
    with open(sys.argv[1], "w") as f:
        json.dump({"command": " ".join(["python", *sys.argv]), "cli": ["mbptt", *ARGS],
                   "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine": "2-core CPU (this project's dev machine)",
                   "jax": jax.__version__, "runs": rows}, f, indent=1)


if __name__ == "__main__":
    main()
