"""Placing a per-seed train state on all local devices with ``jax.sharding``.

The host loop's chunk is ``jit(vmap(update))`` over a state whose leaves carry a leading
seed axis.  With more than one device the state is laid out on a 1-D mesh ``("devices",)``
before the chunk is compiled, and XLA's sharding propagation splits the work:

- the **seed axis** when the number of seeds divides evenly over the devices: every seed
  lives on one device and the program needs no communication at all;
- otherwise the **boat axis** of the rollout state (env states, observations, carries:
  axis 1, after the seed axis) when the boats divide evenly; the network parameters and
  optimiser state are replicated and the gradient is reduced across devices by XLA;
- otherwise everything is replicated (one device's work, run on each).

Placement never changes the numbers beyond float reassociation (tested on 2 forced CPU
devices).  Several processes (:mod:`usv_jax.training.distributed`): the same code lays
the state out over ``jax.devices()`` of all of them.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from usv_jax.training import prng

AXIS = "devices"


def make_mesh(devices=None) -> Mesh:
    return Mesh(np.asarray(devices if devices is not None else jax.devices()), (AXIS,))


def layout(state, seeds: int, num_boats: int, n_devices: int) -> str:
    """Which axis :func:`shard_state` splits: ``"seed"``, ``"boat"`` or ``"replicated"``."""
    if n_devices <= 1:
        return "replicated"
    if seeds % n_devices == 0:
        return "seed"
    if hasattr(state, "rollout") and num_boats % n_devices == 0:
        return "boat"
    return "replicated"


def _put(tree, sharding):
    """``jax.device_put`` that also places on devices of other processes: there every
    process puts the same host value (typed PRNG keys go as their raw key data), which is
    how a multi-process global array is made from data each process holds whole."""
    if jax.process_count() == 1:
        return jax.device_put(tree, sharding)

    placed = jax.tree.map(lambda x: jax.device_put(np.asarray(x), sharding), prng.to_data(tree))
    return prng.from_data(placed, tree)


def shard_state(state, seeds: int, num_boats: int, mesh: Mesh | None = None):
    """``state`` (leading seed axis on every leaf) placed on ``mesh``; returns
    ``(state, layout name)``."""
    mesh = make_mesh() if mesh is None else mesh
    how = layout(state, seeds, num_boats, mesh.size)
    replicated = NamedSharding(mesh, P())
    if how == "seed":
        return _put(state, NamedSharding(mesh, P(AXIS))), how
    if how == "boat":

        def put_rollout(x):
            boats = x.ndim >= 2 and x.shape[1] == num_boats
            return _put(x, NamedSharding(mesh, P(None, AXIS)) if boats else replicated)

        rollout = jax.tree.map(put_rollout, state.rollout)
        rest = _put(state.replace(rollout=None), replicated)
        return rest.replace(rollout=rollout), how
    return _put(state, replicated), how
