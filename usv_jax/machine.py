"""What ran a benchmark or a training run: JAX version and backend, devices, CPU model and id."""

from __future__ import annotations

import os
import platform


def _first_processor(cpuinfo: str | None = None) -> dict:
    """The fields (name -> value) of the first processor in ``cpuinfo`` (default:
    /proc/cpuinfo's text; {} where there is none)."""
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo") as f:
                cpuinfo = f.read()
        except OSError:
            return {}
    fields = {}
    for line in cpuinfo.split("\n\n", 1)[0].splitlines():
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    return fields


def cpu_model() -> str:
    return _first_processor().get("model name") or platform.processor() or platform.machine()


def cpu_id(cpuinfo: str | None = None) -> str:
    """``family F model M`` and the widest x86 vector extension (``AVX-512``, ``AVX2``) of
    the first processor in ``cpuinfo`` (default: /proc/cpuinfo's text; empty where there
    is none): two CPUs of one model name (every "AMD EPYC") can round a matmul
    differently, so a run that is not reproduced bit for bit elsewhere can be traced to
    the CPU that ran it."""
    fields = _first_processor(cpuinfo)
    flags = set(fields.get("flags", "").split())
    isa = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else ""
    family = f"family {fields['cpu family']} model {fields.get('model', '?')}" if "cpu family" in fields else ""
    return ", ".join(p for p in (family, isa) if p)


def info() -> dict:
    import jax

    return {
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "cpu": cpu_model(),
        "cpu_id": cpu_id(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
    }


def describe(m: dict | None = None) -> str:
    """``jax X, CPU model (N cores)``: the line every benchmark prints beside its figures."""
    m = info() if m is None else m
    cpu = f"{m['cpu']}, {m['cpu_id']}" if m.get("cpu_id") else m["cpu"]  # older files have no cpu_id
    return f"jax {m['jax']}, {cpu} ({m['cpu_count']} cores)"
