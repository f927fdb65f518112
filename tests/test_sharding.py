"""Data-parallel BPTT: sharding the batch over 4 (forced host) devices changes nothing, and
`devices=n` uses exactly n devices (catches the mesh built over every device whatever n is,
a batch left unsharded, or one sharded that the devices can't split)."""

import subprocess
import sys
import textwrap

PRELUDE = textwrap.dedent("""
    import os
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    from mbptt_mjx.learn.fit import fit
    from mbptt_mjx.learn.train import TrainConfig, make_train
    from mbptt_mjx.experiments.organism import OrganismConfig, make_env
    from mbptt_mjx.policy import ActorConfig
    assert len(jax.devices()) == 4, jax.devices()
    exp = OrganismConfig(memory="mgu", memory_nodes=3, actor=ActorConfig(hidden=(8,), shortcuts=True))
    cfg = TrainConfig(iterations=20, batch_size=16, lr=1e-2, eval_every=10, val_episodes=64)
""")

TRAIN = textwrap.dedent("""
    out = {}
    for n in (1, 4):
        tr = make_train(make_env(exp), exp.actor, cfg, devices=n)
        ts, hist = fit(tr, [0, 1], progress=False)
        out[n] = (jax.tree_util.tree_leaves(ts.params), hist.validation_reward)
    moved = max(float(np.abs(a - b).max()) for a, b in
                zip(out[1][0], jax.tree_util.tree_leaves(make_train(make_env(exp), exp.actor, cfg).init([0, 1]).params)))
    assert moved > 1e-3, moved  # training did change the parameters
    for a, b in zip(out[1][0], out[4][0]):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out[1][1], out[4][1], rtol=1e-9)
    print("OK")
""")

MESH = textwrap.dedent("""
    # the batch is spread over exactly the devices asked for
    for n in (4, 2, 1):
        tr = make_train(make_env(exp), exp.actor, cfg, devices=n)
        states = jax.jit(lambda k: tr.draw(k, 16))(jax.random.key(0))
        assert len(states.obs.sharding.device_set) == n, (n, states.obs.sharding)
        # split along the batch, not copied to every device
        assert states.obs.addressable_shards[0].data.shape[0] == 16 // n, (n, states.obs.sharding)
    # so is a QMC training batch (drawn through reset_uniform, not reset)
    import dataclasses
    tr = make_train(make_env(exp), exp.actor, dataclasses.replace(cfg, sampling="qmc"), devices=4)
    states = jax.jit(tr.train_states)(jax.random.key(0))
    assert states.obs.shape[0] == 16 and len(states.obs.sharding.device_set) == 4, states.obs.sharding
    assert states.obs.addressable_shards[0].data.shape[0] == 4, states.obs.sharding
    # a set whose size is not a multiple of the devices (a monitor set, say) stays unsharded
    tr = make_train(make_env(exp), exp.actor, cfg, devices=4)
    odd = jax.jit(lambda k: tr.draw(k, 10))(jax.random.key(0))
    assert odd.obs.shape[0] == 10 and len(odd.obs.sharding.device_set) == 1, odd.obs.sharding
    # a batch that only one device can take is accepted on one device, refused on four
    make_train(make_env(exp), exp.actor, TrainConfig(batch_size=10, val_episodes=64), devices=1)

    def refused(message, **kwargs):
        try:
            make_train(make_env(exp), exp.actor, **kwargs)
        except ValueError as e:
            assert message in str(e), e
        else:
            raise AssertionError(f"accepted: {kwargs}")

    refused("batch-size 10 must be a multiple of the number of devices (4)",
            cfg=TrainConfig(batch_size=10, val_episodes=64), devices=4)
    refused("val-episodes 66 must be a multiple of the number of devices (4)",
            cfg=TrainConfig(batch_size=16, val_episodes=66), devices=4)
    refused("devices must be between 1 and 4", cfg=cfg, devices=5)
    print("OK")
""")


def _run(script: str) -> None:
    r = subprocess.run([sys.executable, "-c", PRELUDE + script], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.strip().endswith("OK")


def test_sharded_training_equals_single_device():
    _run(TRAIN)


def test_devices_option_shards_over_exactly_those_devices_and_refuses_what_they_cannot_split():
    _run(MESH)
