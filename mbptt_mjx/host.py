"""What host a measurement ran on, beyond its name: imports nothing of the project and no JAX,
so that every layer that records a machine (the bench, the baselines, the train commands) can."""

from __future__ import annotations


def cpu_vector_isa(cpuinfo: str | None = None) -> str | None:
    """The widest SIMD extension XLA's CPU backend can use here ("avx512", "avx2", "avx", "neon"),
    from /proc/cpuinfo's flags (or the text given); None where they cannot be read. Two hosts that
    both call themselves "AMD EPYC, 2 cores" ran the same organism sweep 2.7x apart, the slower
    one without AVX-512 (the faster one's flags were not recorded; docs/organism.md), so every CPU
    timing names it."""
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo") as f:
                cpuinfo = f.read()
        except OSError:
            return None
    flags = next((set(line.split(":", 1)[1].split()) for line in cpuinfo.splitlines()
                  if line.startswith(("flags", "Features"))), set())
    for isa, flag in (("avx512", "avx512f"), ("avx2", "avx2"), ("avx", "avx"), ("neon", "asimd")):
        if flag in flags:
            return isa
    return None
