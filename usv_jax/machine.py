"""What ran a benchmark or a training run: JAX version and backend, devices, CPU model."""

from __future__ import annotations

import os
import platform


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def info() -> dict:
    import jax

    return {
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
    }


def describe(m: dict | None = None) -> str:
    """``jax X, CPU model (N cores)``: the line every benchmark prints beside its figures."""
    m = info() if m is None else m
    return f"jax {m['jax']}, {m['cpu']} ({m['cpu_count']} cores)"
