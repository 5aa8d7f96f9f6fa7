"""Older versions of this repository side by side with the checkout, for before/after
benchmarks: :func:`worktree` checks a commit out into a git worktree (once), and a
process started with ``PYTHONPATH=<worktree>`` imports that version of ``usv_jax``;
:func:`harness` loads this checkout's ``usv_jax/bench.py`` in such a process, so every
version is driven by the same harness."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def worktree(commit: str) -> str:
    """Path of a worktree of ``commit`` ('HEAD' or '': this checkout itself)."""
    if commit in ("", "HEAD"):
        return REPO
    path = os.path.join(tempfile.gettempdir(), f"usv_jax_{commit}")
    if not os.path.isdir(path):
        subprocess.run(["git", "-C", REPO, "worktree", "add", "--detach", path, commit], check=True)
    return path


def harness():
    """This checkout's ``usv_jax/bench.py``, loaded by path (its ``usv_jax`` imports resolve
    to whichever version is on ``PYTHONPATH``)."""
    spec = importlib.util.spec_from_file_location("harness", os.path.join(REPO, "usv_jax", "bench.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules["harness"] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module
