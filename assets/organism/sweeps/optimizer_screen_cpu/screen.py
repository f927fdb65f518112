"""Screen optimizers on the default POE+MGU organism (monkeypatched make_optimizer)."""
import dataclasses, json, sys, time
import numpy as np, optax, optax.contrib as oc
import mbptt_mjx.learn.train as T
from mbptt_mjx.experiments.organism import OrganismConfig, default_train_config, make_env
from mbptt_mjx.learn.fit import fit

name, seeds = sys.argv[1], [int(s) for s in sys.argv[2].split(",")]
extra = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}

def sched(cfg, peak):
    return optax.warmup_cosine_decay_schedule(0.0 if cfg.warmup else peak, peak, max(cfg.warmup, 1),
                                              max(cfg.iterations, 2), end_value=peak * cfg.lr_final_ratio)

def make_opt(cfg):
    kind = extra.get("kind", "adam")
    lr = sched(cfg, cfg.lr)
    if kind == "muon":
        alr = sched(cfg, extra.get("adam_lr", 1e-2))
        opt = oc.muon(lr, adam_learning_rate=alr, beta=extra.get("beta", 0.95), nesterov=True,
                      adaptive=extra.get("adaptive", False))
    elif kind == "ademamix":
        opt = oc.ademamix(lr, alpha=extra.get("alpha", 5.0), b3=extra.get("b3", 0.9999))
    elif kind == "adopt":
        opt = oc.adopt(lr)
    elif kind == "nadam":
        opt = optax.nadam(lr)
    elif kind == "lion":
        opt = optax.lion(lr)
    else:
        opt = optax.adam(lr, b1=extra.get("b1", 0.9), b2=extra.get("b2", 0.999))
    chain = [optax.clip_by_global_norm(cfg.grad_clip)] if cfg.grad_clip else []
    return optax.chain(*chain, opt)

T.make_optimizer = make_opt
exp = OrganismConfig()
cfg = dataclasses.replace(default_train_config(exp), **extra.get("train", {}))
t0 = time.perf_counter()
train = T.make_train(make_env(exp), exp.actor, cfg)
ts, hist = fit(train, seeds, progress=False)
wall = time.perf_counter() - t0
final = hist.validation_reward[-1]
v = np.array(hist.validation_reward)
first = [next((hist.iteration[i] for i in range(len(v)) if v[i, k] >= 23.88), None) for k in range(len(seeds))]
out = dict(name=name, extra=extra, seeds=seeds, final=final, mean=float(np.mean(final)), wall_s=wall,
           first_23_88=first, rollbacks=len(hist.rollbacks), curve=v[::4].round(3).tolist())
print(json.dumps({k: out[k] for k in ("name", "final", "mean", "wall_s", "first_23_88", "rollbacks")}), flush=True)
json.dump(out, open(f"/work/probe/s17/opt_{name}.json", "w"))
