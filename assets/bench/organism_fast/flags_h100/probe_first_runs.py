import sys, time, os, json
T0 = float(sys.argv[1]); out = {}
def mark(k): out[k] = round(time.time() - T0, 4)
import jax, jax.numpy as jnp
from mbptt_mjx import compile_cache
compile_cache.enable(sys.argv[2]); mark("imported")
jax.devices(); mark("backend")
f_add = jax.jit(lambda x: jnp.tanh(x) * 2.0 + 1.0)
f_dot = jax.jit(lambda a, b: jnp.tanh(a @ b))
a = jnp.ones((200, 64)); b = jnp.ones((64, 64)); mark("arrays")
for name, f, args in (("ew", f_add, (a,)), ("dot", f_dot, (a, b))):
    for i in range(2):
        t = time.time(); jax.block_until_ready(f(*args)); out[f"{name}{i}"] = round(time.time() - t, 4)
print(json.dumps({"label": sys.argv[3], **out}))
