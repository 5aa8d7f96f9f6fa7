"""Exported training programs on disk, so that a warm start skips tracing.

JAX's persistent compilation cache (:mod:`usv_jax.training.compile_cache`) saves the XLA
compile, but every process still traces the chunk function in Python to compute that
cache's key: a few seconds for a training update (env step, networks, loss, optimiser
under ``scan`` and ``vmap``), paid by every run.  This module keeps the traced chunk as a
``jax.export`` artefact (StableHLO) in ``<compile cache>/programs/``, named by a hash of
everything the program depends on: the caller's identity (the run's config and the
chunk length), the source of the ``usv_jax`` package, the versions of the libraries that
shape the trace, the XLA flags, the backend, and the state's tree structure, shapes and
dtypes.  A later run with the same hash deserialises the program instead of tracing it;
the compile that follows hits the persistent cache.  The program is the same, so the
results are identical (``tests/test_training.py`` checks them bit for bit).

Used only for one process on one device (the sharded and multi-process layouts take the
plain ``jit`` path), and whenever exporting or loading fails the plain path runs.  Off
with the compilation cache (``USV_JAX_CACHE=0``) or with ``USV_JAX_PROGRAM_CACHE=0``.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import warnings

import jax
from jax import export

from usv_jax.training.compile_cache import switched_off

_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_LIBRARIES = ("jax", "jaxlib", "flax", "optax", "distrax", "chex", "numpy")
_source_digest = None


def source_digest() -> str:
    """SHA-256 of every ``.py`` file of the installed ``usv_jax`` package (path and bytes)."""
    global _source_digest
    if _source_digest is None:
        h = hashlib.sha256()
        for root, dirs, files in os.walk(_PACKAGE_DIR):
            dirs.sort()
            for name in sorted(f for f in files if f.endswith(".py")):
                path = os.path.join(root, name)
                h.update(os.path.relpath(path, _PACKAGE_DIR).encode())
                with open(path, "rb") as f:
                    h.update(f.read())
        _source_digest = h.hexdigest()
    return _source_digest


def _version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "absent"


def program_key(identity, leaves, treedef) -> str:
    """The hash a program is stored under (see the module docstring for what it covers)."""
    device = jax.devices()[0]
    parts = {
        "identity": identity,
        "source": source_digest(),
        "libraries": {name: _version(name) for name in _LIBRARIES},
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "x64": bool(jax.config.jax_enable_x64),
        "matmul_precision": str(jax.config.jax_default_matmul_precision),
        "backend": [device.platform, device.device_kind, jax.device_count()],
        "tree": str(treedef),
        "leaves": [[list(x.shape), str(x.dtype)] for x in leaves],
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:40]


def compile_state_step(fn, state, identity, directory: str | None):
    """``jax.jit(fn).lower(state).compile()`` for ``fn(state) -> (state, outputs)``, where the
    returned state has ``state``'s structure and ``outputs`` is a dict of arrays; through
    the exported-program cache in ``directory`` when one is given.  Returns
    ``(callable, how)`` with ``how`` one of "traced" (no cache), "exported" (traced and
    stored) or "loaded" (deserialised, not traced)."""
    plain = lambda: (jax.jit(fn).lower(state).compile(), "traced")  # noqa: E731
    if directory is None or switched_off("USV_JAX_PROGRAM_CACHE") or jax.process_count() > 1 or jax.device_count() > 1:
        return plain()
    leaves, treedef = jax.tree.flatten(state)
    path = os.path.join(directory, f"chunk-{program_key(identity, leaves, treedef)}.jaxexport")
    exported, how = None, "loaded"
    if os.path.exists(path):
        try:
            with open(path, "rb") as f:
                exported = export.deserialize(bytearray(f.read()))
        except Exception as e:  # a truncated or foreign file: trace instead
            warnings.warn(f"program cache: could not load {path} ({e}); tracing instead", stacklevel=2)
    if exported is None:

        def flat(*xs):
            out_state, outputs = fn(jax.tree.unflatten(treedef, xs))
            return tuple(jax.tree.leaves(out_state)), outputs

        try:
            exported = export.export(jax.jit(flat))(*leaves)
        except Exception as e:  # something export does not support: the plain path
            warnings.warn(f"program cache: export failed ({e}); compiling without it", stacklevel=2)
            return plain()
        how = "exported"
        try:
            os.makedirs(directory, exist_ok=True)
            tmp = f"{path}.{os.getpid()}.tmp"
            with open(tmp, "wb") as f:
                f.write(exported.serialize())
            os.replace(tmp, path)  # atomic: a reader never sees half a file
        except OSError:  # an unwritable cache only costs the next run its trace
            pass
    compiled = jax.jit(exported.call).lower(*leaves).compile()

    def step(s):
        out_leaves, outputs = compiled(*jax.tree.leaves(s))
        return jax.tree.unflatten(treedef, out_leaves), outputs

    return step, how
