"""Orbax checkpoints of a whole train state (all seeds) plus host-side metadata.

A checkpoint holds everything needed to resume exactly: parameters, optimiser
states, normalisers, RNG keys, env states and recurrent carries, replay buffers, counters.
Typed PRNG keys are stored as their raw ``key_data`` and re-wrapped on restore.
"""

from __future__ import annotations

import json
import os
import zlib

import jax
import numpy as np
import orbax.checkpoint as ocp

from usv_jax.training import prng


class Checkpointer:
    """Keeps the ``max_to_keep`` latest checkpoints of a run under ``directory``."""

    def __init__(self, directory: str, max_to_keep: int = 2):
        # Only this process reads and writes checkpoints, also when several processes train
        # together (usv_jax.training.distributed: process 0 gathers the state and writes).
        alone = ocp.options.MultiprocessingOptions(
            primary_host=jax.process_index(), active_processes={jax.process_index()}
        )
        options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True, multiprocessing_options=alone)
        self.manager = ocp.CheckpointManager(os.path.abspath(directory), options=options)

    def save(self, step: int, state, meta: dict):
        saveable = prng.to_data(state)
        if jax.process_count() > 1:  # orbax refuses one process's device arrays there; host arrays it takes
            saveable = jax.tree.map(np.asarray, saveable)
        self.manager.save(
            step, args=ocp.args.Composite(state=ocp.args.StandardSave(saveable), meta=ocp.args.JsonSave(meta))
        )
        self.manager.wait_until_finished()
        self._write_manifest(step)

    # A CRC32 of every file of a step, written once orbax has finished it, so that a damaged
    # checkpoint is refused before orbax reads it (orbax's own failure on a damaged array
    # leaves its asyncio tasks to print tracebacks at exit).
    def _manifest_path(self, step: int) -> str:
        return os.path.join(str(self.manager.directory), f"manifest_{step}.json")

    def _checksums(self, step: int) -> dict:
        root = os.path.join(str(self.manager.directory), str(step))
        out = {}
        for dirpath, _, files in os.walk(root):
            for f in sorted(files):
                path = os.path.join(dirpath, f)
                crc = 0
                with open(path, "rb") as fh:
                    for block in iter(lambda: fh.read(1 << 22), b""):
                        crc = zlib.crc32(block, crc)
                out[os.path.relpath(path, root)] = crc
        return out

    def _write_manifest(self, step: int):
        tmp = self._manifest_path(step) + ".tmp"
        with open(tmp, "w") as f:
            json.dump(self._checksums(step), f)
        os.replace(tmp, self._manifest_path(step))
        kept = {str(s) for s in self.manager.all_steps()}
        for name in os.listdir(str(self.manager.directory)):  # manifests of steps orbax has deleted
            if name.startswith("manifest_") and name[9:-5] not in kept and name.endswith(".json"):
                os.remove(os.path.join(str(self.manager.directory), name))

    def verify(self, step: int):
        """Raise ValueError if ``step``'s files differ from those its manifest recorded (no
        manifest: a checkpoint of an earlier version, or one killed before it was written)."""
        path = self._manifest_path(step)
        if not os.path.exists(path):
            return
        with open(path) as f:
            want = json.load(f)
        have = self._checksums(step)
        bad = sorted(k for k in set(want) | set(have) if want.get(k) != have.get(k))
        if bad:
            where = os.path.join(str(self.manager.directory), str(step))
            raise ValueError(
                f"checkpoint {where} is damaged ({len(bad)} file(s) differ from its manifest, e.g. {bad[0]}): "
                "restore it from a copy, or delete that step's directory to resume from the checkpoint before it"
            )

    def latest_step(self):
        return self.manager.latest_step()

    def restore(self, like, step: int | None = None):
        """(state, meta) of ``step`` (default: latest); ``like`` is a state (or its
        ``jax.eval_shape``) of the same structure."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError(f"no checkpoint under {self.manager.directory}")
        abstract = jax.eval_shape(prng.to_data, like)
        self.verify(step)
        try:
            out = self.manager.restore(
                step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract), meta=ocp.args.JsonRestore())
            )
        except Exception as e:  # orbax raises many kinds; a damaged checkpoint is never replaced silently
            where = os.path.join(str(self.manager.directory), str(step))
            raise ValueError(
                f"checkpoint {where} is damaged or does not match this run ({type(e).__name__}): restore it "
                "from a copy, or delete that step's directory to resume from the checkpoint before it"
            ) from None
        return prng.from_data(out["state"], like), out["meta"]

    def close(self):
        self.manager.close()
