"""JAX's persistent compilation cache, on by default for the host loop and the CLI, so a
second run of the same configuration skips most of its compilation.

Where: ``$USV_JAX_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/usv-jax/jax`` (by default
``~/.cache/usv-jax/jax``).  ``USV_JAX_CACHE=0`` switches it off.  A cache directory that
JAX was already given (``JAX_COMPILATION_CACHE_DIR``, or ``jax.config`` set by the caller,
as the test suite does) is left alone.
"""

from __future__ import annotations

import os

import jax


def switched_off(variable: str) -> bool:
    """Whether the environment variable ``variable`` turns something off (0, off, false, no)."""
    return os.environ.get(variable, "1").strip().lower() in ("0", "off", "false", "no")


def cache_dir() -> str | None:
    """The directory this process's compilations are cached in (None: off)."""
    if switched_off("USV_JAX_CACHE"):
        return None
    if os.environ.get("USV_JAX_CACHE_DIR"):
        return os.environ["USV_JAX_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "usv-jax", "jax")


def enable() -> str | None:
    """Point JAX's persistent cache at :func:`cache_dir` unless it already has one; returns
    the directory in use (None if off)."""
    current = jax.config.jax_compilation_cache_dir or os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if current:
        return current
    path = cache_dir()
    if path is None:
        return None
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:  # an unwritable cache only costs compile time
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    return path
