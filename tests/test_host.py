"""mbptt_mjx.host's huge pages: the environment glibc needs for them, their effect on a large buffer's
page faults, and the `mbptt` commands that run JAX restarting themselves once under it."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mbptt_mjx import host

REPO = Path(__file__).resolve().parents[1]

huge_pages_here = pytest.mark.skipif(host.huge_pages_environ({}, gpu=False) is None,
                                     reason="needs glibc >= 2.35 and the kernel's THP mode 'madvise'")


def test_the_kernels_mode_is_the_bracketed_word():
    assert host.thp_mode("always [madvise] never\n") == "madvise"
    assert host.thp_mode("[always] madvise never") == "always"
    assert host.thp_mode("") is None


@pytest.mark.skipif(host.huge_pages_environ({}, mode="madvise", gpu=False) is None, reason="needs glibc >= 2.35")
def test_the_environment_asks_glibc_for_huge_pages_once_and_keeps_other_tunables(monkeypatch):
    monkeypatch.setattr(host, "gpu_may_start", lambda environ=None: False)
    env = host.huge_pages_environ({"PATH": "/bin"}, mode="madvise")
    assert env == {"PATH": "/bin", "GLIBC_TUNABLES": "glibc.malloc.hugetlb=1"} and host.huge_pages_on(env)
    both = host.huge_pages_environ({"GLIBC_TUNABLES": "glibc.malloc.tcache_count=0"}, mode="madvise")
    assert both["GLIBC_TUNABLES"] == "glibc.malloc.tcache_count=0:glibc.malloc.hugetlb=1" and host.huge_pages_on(both)
    # nothing to change: set already (a restarted process), asked not to, or a kernel mode where it does nothing
    assert host.huge_pages_environ(env, mode="madvise") is None
    assert host.huge_pages_environ({"MBPTT_MALLOC": "default"}, mode="madvise") is None
    assert host.huge_pages_environ({}, mode="always") is None and host.huge_pages_environ({}, mode="never") is None
    # a machine where JAX may start on a GPU: none (they slowed the start there)
    assert host.huge_pages_environ({}, mode="madvise", gpu=True) is None
    assert not host.huge_pages_on({}) and not host.huge_pages_on({"GLIBC_TUNABLES": "glibc.malloc.hugetlb=0"})


def test_a_gpu_may_start_where_a_gpus_device_node_exists_unless_jax_is_held_to_the_cpu(monkeypatch):
    import os.path

    monkeypatch.setattr(os.path, "exists", lambda path: path == "/dev/nvidiactl")
    assert host.gpu_may_start({}) and host.gpu_may_start({"JAX_PLATFORMS": "cuda,cpu"})
    assert not host.gpu_may_start({"JAX_PLATFORMS": "cpu"}) and not host.gpu_may_start({"JAX_PLATFORMS": " CPU "})
    monkeypatch.setattr(os.path, "exists", lambda path: False)
    assert not host.gpu_may_start({})


def _run(code: str, env: dict) -> list[str]:
    """Run `code` in a fresh Python process under `env`; its stdout's lines."""
    env = dict(env, PYTHONPATH=str(REPO), JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, check=True, env=env)
    return out.stdout.strip().splitlines()


# a 100 MB buffer malloc'ed and written, as XLA's temporaries are on every call (through malloc itself:
# NumPy asks the kernel for huge pages for its large arrays, XLA does not): its page faults
FAULTS = """
    import ctypes, json, resource
    libc = ctypes.CDLL(None)
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    n = 100_000_000  # above glibc's largest mmap threshold (32 MB): mapped fresh from the kernel
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    ctypes.memset(libc.malloc(n), 1, n)
    print(json.dumps(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0))
"""


@huge_pages_here
def test_with_huge_pages_a_large_buffer_faults_a_fraction_of_its_pages_in():
    plain = {k: v for k, v in os.environ.items() if k != "GLIBC_TUNABLES"}
    pages = 100e6 / os.sysconf("SC_PAGE_SIZE")
    assert json.loads(_run(FAULTS, plain)[-1]) > 0.5 * pages  # every 4 kB page, one fault each
    assert json.loads(_run(FAULTS, host.huge_pages_environ(plain, gpu=False))[-1]) < 0.25 * pages  # 2 MB at a time


@pytest.mark.parametrize("group, restarts", [("organism", True), ("render", True), ("maze", False)])
def test_the_commands_that_run_jax_restart_once_under_huge_pages_before_anything_else(group, restarts):
    code = f"""
        import os, sys
        print(os.environ.get("GLIBC_TUNABLES", "none"), "jax" in sys.modules, flush=True)
        sys.argv = ["mbptt", "{group}", "--help"]
        from mbptt_mjx import cli
        try:
            cli.main()
        except SystemExit:
            pass
    """
    plain = {k: v for k, v in os.environ.items() if k not in ("GLIBC_TUNABLES", "MBPTT_MALLOC")}
    lines = [line for line in _run(code, plain) if line.startswith(("none", "glibc"))]
    # _run holds JAX to the CPU, where a restart is due wherever glibc and the kernel allow
    expected = ["none False"] + (["glibc.malloc.hugetlb=1 False"]
                                 if restarts and host.huge_pages_environ(plain, gpu=False) else [])
    assert lines == expected
    # MBPTT_MALLOC=default: no restart
    lines = [line for line in _run(code, dict(plain, MBPTT_MALLOC="default")) if line.startswith(("none", "glibc"))]
    assert lines == ["none False"]
