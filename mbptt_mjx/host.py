"""What host a measurement ran on, beyond its name: imports nothing of the project and no JAX,
so that every layer that records a machine (the bench, the baselines, the train commands) can."""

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
