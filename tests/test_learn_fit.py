"""The training loop's divergence guard, end to end: `fit` really continues from
the parameters it restored for a fallen seed."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mbptt_mjx import checkpoint as ckpt
from mbptt_mjx import compile_cache
from mbptt_mjx.experiments.organism import OrganismConfig, make_env
from mbptt_mjx.learn import programs
from mbptt_mjx.learn.fit import fit
from mbptt_mjx.learn.train import TrainConfig, make_train
from mbptt_mjx.tasks.organism import OrganismTaskConfig
from mbptt_mjx.policy import ActorConfig

CHUNK, CHUNKS = 5, 8


@pytest.fixture(scope="module")
def guarded_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("guarded")
    cfg = OrganismConfig(task=OrganismTaskConfig(task="poe", horizon=15), memory="mgu", memory_nodes=2,
                         actor=ActorConfig(hidden=(6,), shortcuts=True))
    # a high rate and a tiny tolerance: most chunks whose monitor score does not rise roll back
    tc = TrainConfig(iterations=CHUNK * CHUNKS, batch_size=8, lr=5e-2, eval_every=CHUNK, val_episodes=32,
                     monitor_episodes=64, rollback=1e-6, keep_checkpoints=CHUNKS + 1)
    trainer = make_train(make_env(cfg), cfg.actor, tc)
    ts, hist = fit(trainer, [0, 1], out_dir=out, progress=False)
    states = [ckpt.load(p, trainer.init([0, 1])) for p in ckpt.list_checkpoints(out)]
    return trainer, ts, hist, states


def _seed(tree, k):
    return jax.tree_util.tree_map(lambda x: np.asarray(x[k]), tree)


def _same(a, b):
    return all(np.array_equal(x, y) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))


def test_fit_continues_from_the_restored_parameters_of_a_fallen_seed(guarded_run):
    """Catches a loop that records a rollback but goes on training (or saves)
    the fallen parameters, restores the wrong chunk's parameters, or restores
    the RNG key / step count too: after every chunk, the kept state's monitor
    score is the one recorded; a seed that rolled back holds exactly the
    parameters of its best chunk so far, with the current step count and key;
    and the next chunk starts from that restored state."""
    trainer, ts, hist, states = guarded_run
    assert len(states) == CHUNKS
    mon = np.asarray(hist.monitor_reward)  # (chunks, seeds), after any rollback
    fell = {(int(it) // CHUNK - 1, int(k)) for it, k, _ in hist.rollbacks}
    assert len(fell) >= 2, "the test needs rollbacks"
    for j, s in enumerate(states):
        # what was kept scores what was recorded (a kept fallen state would score lower)
        score = np.asarray(trainer.evaluate(s.params, trainer.monitor_states())[0])
        np.testing.assert_allclose(score, mon[j], rtol=0, atol=1e-9)
        for k in (0, 1):
            if (j, k) in fell:
                best = int(np.argmax(mon[: j + 1, k]))  # the first chunk that reached the best score
                assert best < j
                np.testing.assert_array_equal(mon[j, k], mon[best, k])
                assert _same(_seed(s.params, k), _seed(states[best].params, k))
                np.testing.assert_array_equal(_seed(s.key, k), _seed(_chunk(trainer, states[j - 1]).key, k))
    # continuation: each chunk's pre-guard result is one chunk of training from the kept state
    for j in range(1, CHUNKS):
        nxt = _chunk(trainer, states[j - 1])
        for k in (0, 1):
            if (j, k) not in fell:
                assert _same(_seed(nxt, k), _seed(states[j], k)), (j, k)
            else:  # counters go on from the chunk even when the floats are restored
                ints = [x for x in jax.tree_util.tree_leaves(states[j].opt_state) if x.dtype.kind in "iu"]
                ints_n = [x for x in jax.tree_util.tree_leaves(nxt.opt_state) if x.dtype.kind in "iu"]
                for a, b in zip(ints, ints_n):
                    np.testing.assert_array_equal(np.asarray(a)[k], np.asarray(b)[k])
    assert _same(ts, states[-1])


def _chunk(trainer, ts):
    return trainer.chunk(ts, CHUNK)[0]


def test_guard_boundaries_a_drop_of_exactly_the_tolerance_and_a_tie():
    """Catches an off-by-equality guard (mutation testing found both
    survivors): a seed exactly `drop` below its best has not fallen "more than
    drop" and keeps its state; a later state that only ties the best score does
    not replace the best (the first state that reached it stays)."""
    from mbptt_mjx.learn.train import TrainState, guard_init, guard_update

    def state(w):
        return TrainState({"w": jnp.asarray([[w]])}, (jnp.asarray([3], jnp.int32),), jnp.asarray([[1, 2]], jnp.uint32))

    first, other, tie = state(1.0), state(2.0), state(3.0)
    gs, ts, score, fell = guard_update(guard_init(first), first, np.array([10.0]), 0.5)
    assert not fell.any() and float(ts.params["w"][0, 0]) == 1.0
    gs, ts, score, fell = guard_update(gs, other, np.array([9.5]), 0.5)  # exactly 10 - 0.5
    assert not fell.any() and float(ts.params["w"][0, 0]) == 2.0 and score.tolist() == [9.5]
    gs, ts, score, fell = guard_update(gs, tie, np.array([10.0]), 0.5)
    assert not fell.any() and float(ts.params["w"][0, 0]) == 3.0
    assert float(gs.best.params["w"][0, 0]) == 1.0 and gs.best_value.tolist() == [10.0]
    gs, ts, score, fell = guard_update(gs, other, np.array([9.25]), 0.5)  # more than 0.5 below: back to the first
    assert fell.tolist() == [True] and float(ts.params["w"][0, 0]) == 1.0


def test_where_seeds_picks_every_leaf_per_seed_and_floats_only_on_request():
    """Catches a wrong default of `floats_only` (it survived mutation testing: the
    guard never reads the integer leaves of its best state) and a mask applied
    to the wrong axis: seed k of every leaf comes from `a` where mask[k]."""
    from mbptt_mjx.learn.train import where_seeds

    a = {"f": jnp.asarray([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]), "i": jnp.asarray([1, 2, 3], jnp.int32)}
    b = {"f": -a["f"], "i": -a["i"]}
    mask = np.array([True, False, True])
    got = where_seeds(mask, a, b)
    np.testing.assert_array_equal(got["f"], [[1.0, 1.0], [-2.0, -2.0], [3.0, 3.0]])
    np.testing.assert_array_equal(got["i"], [1, -2, 3])
    floats = where_seeds(mask, a, b, floats_only=True)
    np.testing.assert_array_equal(floats["f"], got["f"])
    np.testing.assert_array_equal(floats["i"], [-1, -2, -3])


def test_start_from_gives_every_seed_the_parameters_and_a_fresh_optimizer_and_refuses_another_actor():
    """start_from (behind --init-from): every seed gets the given parameters, Adam's moments and
    count start again at zero (the moments of the old run would push the new one), the seeds'
    keys are kept (their batches still differ); another structure or shape is a ValueError."""
    import optax

    from mbptt_mjx.learn.train import TrainState, start_from

    opt = optax.adam(1e-3)
    params = {"w": jnp.ones((2, 3, 4)), "b": jnp.ones((2, 4))}
    used = jax.vmap(opt.init)(params)
    used = jax.tree_util.tree_map(lambda x: x + 5 if jnp.issubdtype(x.dtype, jnp.floating) else x + 7, used)
    ts = TrainState(params, used, jnp.asarray([[1, 2], [3, 4]], jnp.uint32))
    new = {"w": jnp.arange(12.0).reshape(3, 4), "b": -jnp.ones(4)}
    out = start_from(opt, ts, new)
    for k in range(2):
        assert _same(_seed(out.params, k), new)
    fresh = jax.vmap(opt.init)(out.params)
    assert _same(out.opt_state, fresh) and not _same(out.opt_state, used)
    assert np.array_equal(out.key, ts.key)
    with pytest.raises(ValueError, match=r"\['w'\] has shape \(4, 3\), this actor's \(3, 4\)"):
        start_from(opt, ts, {"w": jnp.ones((4, 3)), "b": jnp.ones(4)})
    with pytest.raises(ValueError, match="structure differs"):
        start_from(opt, ts, {"w": jnp.ones((3, 4))})


def test_a_precompiled_fit_trains_exactly_as_a_plain_one(guarded_run):
    """`fit(precompile=True)` (the first chunk and the validation and monitor passes compiled ahead of
    time on background threads, from abstract shapes) gives the run of a plain `fit`, bit for bit:
    the executables compiled ahead are the ones the loop would have compiled."""
    trainer, ts, hist, _ = guarded_run
    ts2, hist2 = fit(trainer, [0, 1], progress=False, precompile=True)
    assert _same(ts2.params, ts.params)
    assert hist2.validation_reward == hist.validation_reward and hist2.rollbacks == hist.rollbacks


def test_a_fit_through_the_store_of_traced_programs_trains_exactly_as_a_plain_one_and_loads_them_next_time(
        guarded_run, tmp_path, monkeypatch):
    """With a `program_key` and the compilation cache on, the first run exports the seeds'
    initialisation, the draws of the validation and monitor sets, its first chunk and its validation
    and monitor passes, the next loads all six instead of tracing them (with and without the
    ahead-of-time threads), and both draw the same sets and train bit for bit as a plain `fit`
    (each with a fresh trainer, which has drawn no set yet); without a key the store is not asked."""
    trainer, ts, hist, _ = guarded_run
    monkeypatch.setenv(programs.ENV, "on")
    compile_cache.enable(tmp_path / "cc")  # conftest's fixture gives the suite's cache back after the test
    seen, real = [], programs.compiled

    def spy(*args, **kwargs):
        fn, loaded = real(*args, **kwargs)
        seen.append((args[3], loaded))
        return fn, loaded

    monkeypatch.setattr(programs, "compiled", spy)
    names = sorted(["init", "draw32", "draw64", f"chunk{CHUNK}", "evaluate32", "evaluate64"])
    for precompile in (False, True):
        fresh = make_train(trainer.env, trainer.actor, trainer.cfg)
        ts2, hist2 = fit(fresh, [0, 1], progress=False, precompile=precompile, program_key={"test": "guarded"})
        assert _same(ts2.params, ts.params)
        assert hist2.validation_reward == hist.validation_reward and hist2.rollbacks == hist.rollbacks
        assert _same(fresh.validation_states(), trainer.validation_states())
        assert _same(fresh.monitor_states(), trainer.monitor_states())
    assert sorted(seen) == [(name, loaded) for name in names for loaded in (False, True)]
    assert programs.entries() == 6
    fit(trainer, [0, 1], progress=False)
    assert len(seen) == 12


def test_a_warm_start_is_the_guards_first_best_state(guarded_run):
    """A run from `start_params` with the guard on: a seed that the first chunk throws below
    the start's monitor score gets the start's parameters back (before, the guard's best began
    at -inf, so the first chunk's state, however bad, became the best and a good start was lost)."""
    trainer, ts, _, _ = guarded_run
    start = _seed(ts.params, 0)
    # a rate that wrecks a trained controller in a few updates, and a tiny tolerance
    wreck = make_train(trainer.env, trainer.actor,
                       TrainConfig(iterations=CHUNK, batch_size=8, lr=1.0, eval_every=CHUNK, val_episodes=32,
                                   monitor_episodes=64, rollback=1e-6))
    start_score = np.asarray(wreck.evaluate(jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), start),
                                            wreck.monitor_states())[0])
    ts2, hist = fit(wreck, [0, 1], progress=False, start_params=start)
    fell = {int(k) for it, k, raw in hist.rollbacks if it == CHUNK and raw < start_score[int(k)]}
    assert fell and len(fell) == len(hist.rollbacks), hist.rollbacks  # the first chunk fell below the start
    for k in (0, 1):
        if k in fell:  # back at the start, scored as the start
            assert _same(_seed(ts2.params, k), start)
            assert hist.monitor_reward[0][k] == pytest.approx(start_score[k], abs=1e-9)
        else:  # a seed the chunk did not throw below the start keeps its own state
            assert hist.monitor_reward[0][k] >= start_score[k] - 1e-6
