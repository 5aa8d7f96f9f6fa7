import importlib.util
import os
import shutil
import tempfile

import jax
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

# Many tests build the same tiny programs again (a resumed run recompiles the chunk of the
# run it resumes, the CLI retrains a preset). A compilation cache that lives for one test
# session turns those repeats into cache hits; every session still starts cold, so the
# suite's time on a fresh machine is what CI sees. Subprocesses (notebook kernels, the
# 2-device helper) inherit it through the environment.
_OWN_CACHE = "JAX_COMPILATION_CACHE_DIR" not in os.environ
_CACHE = os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="usv_jax_test_xla_"))
# Every program is cached, however quick its compile, here and (through the environment) in
# the subprocesses, whose defaults would skip programs compiled in under a second: a
# fault-injection helper run takes 11 s instead of 13 s once the cache holds its programs.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
jax.config.update("jax_compilation_cache_dir", _CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


@pytest.fixture
def experiment():
    """A loader of the scripts in ``experiments/`` by name (the folder is no package)."""

    def load(name: str):
        path = os.path.join(os.path.dirname(__file__), "..", "experiments", f"{name}.py")
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load


def pytest_sessionfinish(session, exitstatus):
    if _OWN_CACHE:
        shutil.rmtree(_CACHE, ignore_errors=True)
