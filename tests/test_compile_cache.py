"""The persistent compilation cache (mbptt_mjx.compile_cache) and the CLI's --compile-cache."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mbptt_mjx import compile_cache

REPO = Path(__file__).resolve().parent.parent
FAST = ["organism", "train", "--task", "fixed", "--memory-nodes", "2", "--hidden", "4", "--horizon", "5",
        "--batch-size", "4", "--iterations", "4", "--eval-every", "2", "--val-episodes", "8", "--no-progress",
        "--no-figures", "--json"]


def test_the_flag_beats_the_environment_which_beats_the_default(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv(compile_cache.ENV, raising=False)
    assert compile_cache.resolve(None) == tmp_path / "xdg" / "mbptt_mjx" / "jax"
    monkeypatch.setenv(compile_cache.ENV, str(tmp_path / "env"))
    assert compile_cache.resolve(None) == tmp_path / "env"
    assert compile_cache.resolve(str(tmp_path / "flag")) == tmp_path / "flag"
    assert compile_cache.resolve("off") is None and compile_cache.resolve(" OFF ") is None
    monkeypatch.setenv(compile_cache.ENV, "off")
    assert compile_cache.resolve(None) is None
    assert compile_cache.resolve(str(tmp_path / "flag")) == tmp_path / "flag"


def test_enable_keeps_even_a_tiny_program_and_off_keeps_none(tmp_path):
    import jax
    import jax.numpy as jnp

    try:
        assert compile_cache.enable(tmp_path / "c") == (tmp_path / "c").resolve()
        jax.jit(lambda x: jnp.sin(x) * 3.25 + 0.5)(jnp.arange(7.0)).block_until_ready()
        kept = list((tmp_path / "c").iterdir())
        assert kept, "a program that compiles in milliseconds is kept too"
        assert compile_cache.entries(tmp_path / "c") == len(kept)
        assert compile_cache.entries(tmp_path / "not made") == compile_cache.entries(None) == 0
    finally:
        assert compile_cache.enable(None) is None
    jax.jit(lambda x: jnp.cos(x) * 1.75 - 0.5)(jnp.arange(5.0)).block_until_ready()
    assert list((tmp_path / "c").iterdir()) == kept, "nothing is written once it is off"
    assert jax.config.jax_compilation_cache_dir is None


def _train(out: Path, cache: str, programs: str = "off") -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO), JAX_PLATFORMS="cpu", MBPTT_PROGRAM_CACHE=programs)
    env.pop(compile_cache.ENV, None)
    r = subprocess.run([sys.executable, "-m", "mbptt_mjx.cli", *FAST, "--out", str(out), "--compile-cache", cache],
                       capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _kept(folder: Path) -> dict[str, int]:
    """Every file under `folder` (the compiled programs, and the traced ones in programs/) with its
    modification time: a file written again would show a newer one."""
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("programs", ["off", "on"])
def test_a_second_run_loads_every_program_from_the_cache_and_trains_the_same(tmp_path, programs):
    """With the store of traced programs on (the CLI's default) as well, which keeps the seeds'
    initialisation, the draws of the validation and monitor sets, the training chunk and the
    validation and monitor passes traced (mbptt_mjx.learn.programs)."""
    cache = tmp_path / "cache"
    first = _train(tmp_path / "a", str(cache), programs)
    entries = _kept(cache)
    assert compile_cache.entries(cache) >= 5  # set-up, training chunk, validation, monitor pass, ...
    traced = sorted(k for k in entries if k.startswith("programs/"))
    assert [k.split("-")[0] for k in traced] == ([] if programs == "off" else
                                                 ["programs/chunk2", "programs/draw2000", "programs/draw8",
                                                  "programs/evaluate2000", "programs/evaluate8", "programs/init"])
    second = _train(tmp_path / "b", str(cache), programs)
    assert _kept(cache) == entries, "every program was found: none compiled or traced again"
    assert second["per_seed_final_validation_reward"] == first["per_seed_final_validation_reward"]
    off = _train(tmp_path / "c", "off", programs)
    assert off["per_seed_final_validation_reward"] == first["per_seed_final_validation_reward"]
    assert _kept(cache) == entries


def test_an_unusable_cache_folder_is_one_clear_error(tmp_path, capsys):
    from mbptt_mjx.cli import main

    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code = main([*FAST, "--out", str(tmp_path / "run"), "--compile-cache", str(blocker / "sub")])
    err = capsys.readouterr().err
    assert code == 2 and "--compile-cache" in err and "off" in err
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").glob("*.ckpt*"))
