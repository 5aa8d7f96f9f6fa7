"""Training over several processes (hosts) on JAX's own distributed runtime.

Every process runs the same host loop (:func:`usv_jax.training.loop.train`) on its share
of one global device mesh: the train state is laid out as on one host's devices
(:mod:`usv_jax.training.sharding`: by seed when the seeds divide over all devices, else by
boat), each jitted chunk runs on every process at once, and XLA moves what the layout
needs (nothing by seed; the gradient all-reduce by boat) with CPU collectives over gloo.

Only process 0 touches the run directory: it opens the run, restores a checkpoint on
resume and broadcasts the config and the state to the others, and writes the metrics,
evaluations, checkpoints, plots and summary.  The other processes read and write nothing;
they take part in the collective steps only: the chunks, the gathers of metrics (every
chunk) and of the whole state (where process 0 evaluates or checkpoints), and the stop
decision (Ctrl-C or a callback on process 0 stops every process after the same chunk).

Start each process with :func:`initialize` (``usv-jax train --coordinator HOST:PORT
--num-processes N --process-id I``; under SLURM or Open MPI the three can be left out).
"""

from __future__ import annotations

import json

import jax
import numpy as np

from usv_jax.training import prng


def initialize(coordinator: str | None = None, num_processes: int | None = None, process_id: int | None = None):
    """Join the cluster before any other JAX call (``jax.distributed.initialize`` with CPU
    collectives over gloo); all three None: detected from SLURM / Open MPI."""
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)


def shutdown():
    """Leave the cluster (every process, once its work is done), before the interpreter exits."""
    if active():
        jax.distributed.shutdown()


def active() -> bool:
    """More than one process takes part."""
    return jax.process_count() > 1


def is_primary() -> bool:
    """This process writes the run's files."""
    return jax.process_index() == 0


def gather(tree):
    """The full value of every leaf of ``tree`` (global arrays laid out over all
    processes), on every process, as host arrays (typed PRNG keys stay keys).  Collective:
    every process must call it at the same point."""
    from jax.experimental import multihost_utils

    if not active():
        return tree
    return prng.from_data(multihost_utils.process_allgather(prng.to_data(tree), tiled=True), tree)


def broadcast(tree):
    """Process 0's value of every leaf of ``tree`` on every process (the others pass a tree
    of the same structure, shapes and dtypes).  Collective."""
    from jax.experimental import multihost_utils

    if not active():
        return tree
    host = jax.tree.map(np.asarray, prng.to_data(tree))
    return prng.from_data(multihost_utils.broadcast_one_to_all(host), tree)


def broadcast_json(obj):
    """Process 0's JSON-serialisable ``obj`` on every process (the others pass anything)."""
    if not active():
        return obj
    data = np.frombuffer(json.dumps(obj).encode(), np.uint8) if is_primary() else np.zeros(0, np.uint8)
    n = int(broadcast(np.asarray([data.size], np.int64))[0])
    data = broadcast(data if is_primary() else np.zeros(n, np.uint8))
    return json.loads(bytes(np.asarray(data)).decode())


def agree(flag: bool) -> bool:
    """Process 0's ``flag`` on every process (e.g. whether to stop after this chunk)."""
    if not active():
        return flag
    return bool(broadcast(np.asarray(flag, np.int32)))
