"""Older versions of this repository side by side with the checkout, for before/after
benchmarks: :func:`worktree` checks a commit out into a git worktree (once), and a
process started with ``PYTHONPATH=<worktree>`` imports that version of ``usv_jax``."""

from __future__ import annotations

import os
import subprocess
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
