"""What host a measurement ran on, beyond its name, and how the C library allocates memory there:
imports nothing of the project and no JAX, so that every layer that records a machine (the bench,
the baselines, the train commands) can, and a command can set its process up before JAX starts."""

from __future__ import annotations


def _cpuinfo(cpuinfo: str | None) -> str | None:
    """`cpuinfo`, or /proc/cpuinfo's text when None (None where it cannot be read)."""
    if cpuinfo is not None:
        return cpuinfo
    try:
        with open("/proc/cpuinfo") as f:
            return f.read()
    except OSError:
        return None


def _field(cpuinfo: str, *names: str) -> str | None:
    """The value of the first line of `cpuinfo` that starts with one of `names`."""
    return next((line.split(":", 1)[1].strip() for line in cpuinfo.splitlines() if line.startswith(names)), None)


def cpu_model(cpuinfo: str | None = None) -> str | None:
    """The CPU's model name ("AMD EPYC"), from /proc/cpuinfo (or the text given); None where unknown."""
    text = _cpuinfo(cpuinfo)
    return _field(text, "model name") if text else None


def cpu_vector_isa(cpuinfo: str | None = None) -> str | None:
    """The widest SIMD extension XLA's CPU backend can use here ("avx512", "avx2", "avx", "neon"),
    from /proc/cpuinfo's flags (or the text given); None where they cannot be read. Two hosts that
    both call themselves "AMD EPYC, 2 cores" ran the same organism sweep 2.7x apart, the slower
    one without AVX-512 (the faster one's flags were not recorded; docs/organism.md), so every CPU
    timing names it."""
    text = _cpuinfo(cpuinfo)
    flags = set((_field(text, "flags", "Features") or "").split()) if text else set()
    for isa, flag in (("avx512", "avx512f"), ("avx2", "avx2"), ("avx", "avx"), ("neon", "asimd")):
        if flag in flags:
            return isa
    return None


MALLOC_ENV = "MBPTT_MALLOC"
HUGE_PAGES_TUNABLE = "glibc.malloc.hugetlb=1"
THP_SETTING = "/sys/kernel/mm/transparent_hugepage/enabled"
GPU_DEVICE_NODES = ("/dev/nvidiactl", "/dev/kfd")  # an NVIDIA driver's; AMD ROCm's


def thp_mode(setting: str | None = None) -> str | None:
    """The kernel's transparent-huge-page mode ("always", "madvise", "never"), from `THP_SETTING`'s
    text (or the text given: "always [madvise] never"); None where it cannot be read."""
    if setting is None:
        try:
            with open(THP_SETTING) as f:
                setting = f.read()
        except OSError:
            return None
    return next((w[1:-1] for w in setting.split() if w.startswith("[") and w.endswith("]")), None)


def _glibc_version() -> tuple[int, ...] | None:
    """glibc's version, (2, 36); None where the C library is not glibc."""
    import ctypes

    try:
        fn = ctypes.CDLL(None).gnu_get_libc_version
    except (OSError, AttributeError):
        return None
    fn.restype = ctypes.c_char_p
    return tuple(int(x) for x in fn().decode().split(".")[:2])


def gpu_may_start(environ: dict | None = None) -> bool:
    """Whether JAX may start on a GPU here: its platforms (``JAX_PLATFORMS`` in `environ`, default:
    os.environ) are not the CPU alone and an NVIDIA or AMD GPU's device node exists."""
    import os

    environ = os.environ if environ is None else environ
    platforms = {p.strip() for p in environ.get("JAX_PLATFORMS", "").lower().split(",") if p.strip()}
    return not (platforms and platforms <= {"cpu"}) and any(os.path.exists(n) for n in GPU_DEVICE_NODES)


def huge_pages_environ(environ: dict | None = None, mode: str | None = None, gpu: bool | None = None) -> dict | None:
    """`environ` (default: os.environ) with glibc asked to back its large allocations with
    transparent huge pages (``GLIBC_TUNABLES=glibc.malloc.hugetlb=1``); None where there is nothing
    to change: it is set already, ``MBPTT_MALLOC=default`` says not to, the C library is not glibc
    2.35 or later, the kernel's mode (`mode`, default: :func:`thp_mode`) is not "madvise" (with
    "always" every allocation has them, with "never" none can), or JAX may start on a GPU (`gpu`,
    default: :func:`gpu_may_start`): on an H200 machine the huge pages made the MJX organism's
    warm time to 23.0 from the launch 0.8-2.1 s slower and its cold one 3.8-5.5 s (the host's own
    allocations at the start, compiling and loading programs; docs/organism.md, "The gradient's page
    faults"), and its gradients' temporaries live in the GPU's memory anyway.

    Why: XLA's CPU runtime allocates each call's temporaries as one buffer and frees it when the
    call ends. glibc maps a buffer that large (the gradient of 10,000 organism trajectories:
    130 MB, every step's stored residuals) fresh from the kernel on every call and unmaps it
    afterwards, so every call faults each of its 4 kB pages in again: 29% of that gradient's perf
    samples on the 2-core CPU were in the kernel (docs/organism.md, "The gradient's page faults").
    With huge pages the same buffer needs about 65 faults of 2 MB. glibc reads its tunables when a
    process starts, hence :func:`reexec_with_huge_pages`. (Keeping the freed memory instead, through
    ``mallopt``, needs a single malloc arena for every thread, whose lock made the gradient of 1,000
    trajectories 2-17% slower there.)"""
    import os

    environ = dict(os.environ if environ is None else environ)
    tunables = environ.get("GLIBC_TUNABLES", "")
    if (environ.get(MALLOC_ENV, "").strip().lower() == "default" or "glibc.malloc.hugetlb" in tunables
            or (_glibc_version() or (0,)) < (2, 35) or (mode or thp_mode()) != "madvise"
            or (gpu_may_start(environ) if gpu is None else gpu)):
        return None
    environ["GLIBC_TUNABLES"] = f"{tunables}:{HUGE_PAGES_TUNABLE}" if tunables else HUGE_PAGES_TUNABLE
    return environ


def huge_pages_on(environ: dict | None = None) -> bool:
    """Whether this process's glibc was started with :data:`HUGE_PAGES_TUNABLE`."""
    import os

    return HUGE_PAGES_TUNABLE in (os.environ if environ is None else environ).get("GLIBC_TUNABLES", "").split(":")


def reexec_with_huge_pages() -> None:
    """Replace this process by itself, the same interpreter, options and arguments, under
    :func:`huge_pages_environ`; return at once where that is None. For a command's own process
    only, before it starts any work (the `mbptt` commands that run JAX, ``scripts/bench.py``):
    the process keeps its id, and everything it did before is done again."""
    import os
    import sys

    environ = huge_pages_environ()
    if environ is None:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, [sys.executable, *sys.orig_argv[1:]], environ)
