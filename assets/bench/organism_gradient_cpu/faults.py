"""Page faults and seconds per call of the default POE + MGU gradient (analytic body, 30 steps), with
glibc's default settings and with transparent huge pages (GLIBC_TUNABLES=glibc.malloc.hugetlb=1, as
the mbptt commands and scripts/bench.py run), each in a fresh process, at 1,000 and 10,000 trajectories.

    python assets/bench/organism_gradient_cpu/faults.py --out assets/bench/organism_gradient_cpu/faults.json
"""
import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
import jax, jax.numpy as jnp
from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.learn.rollout import episode_return, rollout
from mbptt_mjx.policy import apply_actor, init_actor
batch, calls = int(sys.argv[1]), 20
cfg = OrganismConfig()
env = make_env(cfg)
kp, ks = jax.random.split(jax.random.key(0))
params = init_actor(kp, cfg.actor, env.obs_size, env.action_size)
states = jax.vmap(env.reset)(jax.random.split(ks, batch))
def mean_return(p, s):
    _, traj = jax.vmap(lambda s0: rollout(env, lambda q, o: apply_actor(cfg.actor, q, o), p, s0, cfg.task.horizon))(s)
    return jnp.sum(episode_return(traj)) / batch
grad = jax.jit(jax.grad(mean_return))
jax.block_until_ready(grad(params, states))
r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
best = float("inf")
for _ in range(calls):
    t = time.perf_counter(); jax.block_until_ready(grad(params, states)); best = min(best, time.perf_counter() - t)
r1, t1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
print(json.dumps({"batch": batch, "minor_faults_per_call": (r1.ru_minflt - r0.ru_minflt) / calls,
                  "system_cpu_s_per_call": (r1.ru_stime - r0.ru_stime) / calls,
                  "user_cpu_s_per_call": (r1.ru_utime - r0.ru_utime) / calls,
                  "mean_s_per_call": (t1 - t0) / calls, "best_s_per_call": best}))
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    from mbptt_mjx.bench import device_name
    from mbptt_mjx.checkpoint import atomic_write_json
    from mbptt_mjx.host import thp_mode

    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    rows = []
    for rnd in (1, 2):
        for batch in (1000, 10000):
            for malloc in ("default", "huge-pages"):
                env = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"}
                env.update(PYTHONPATH=repo, JAX_PLATFORMS="cpu")
                if malloc == "huge-pages":
                    env["GLIBC_TUNABLES"] = "glibc.malloc.hugetlb=1"
                out = subprocess.run([sys.executable, "-c", CHILD, str(batch)], env=env, check=True,
                                     capture_output=True, text=True).stdout
                row = dict(json.loads(out.strip().splitlines()[-1]), malloc=malloc, round=rnd)
                print(json.dumps(row), flush=True)
                rows.append(row)
    atomic_write_json(args.out, {"command": "python assets/bench/organism_gradient_cpu/faults.py --out " + args.out,
                                 "device": device_name(), "transparent_huge_pages": thp_mode(), "rows": rows})


if __name__ == "__main__":
    main()
