"""Deployable policies: a run's deterministic policy as one self-contained file.

:func:`export` (``usv-jax export RUN_DIR --out policy.bin``) serialises, with
``jax.export``, the function ``(obs [B, D], carry) -> (action [B, 2], carry)`` of one seed
of a trained run, its parameters baked in and the batch size ``B`` symbolic.  The
recurrent state is an explicit input and output (a tuple of arrays; empty for the MLP), so
the caller owns it.  :func:`load` returns an :class:`ExportedPolicy`, which needs jax and
numpy only: no flax, no usv-jax training code, no config.

In a control loop::

    policy = usv_jax.policy.load("policy.bin")
    carry = policy.initial_carry(num_boats)         # zeros: the start of an episode
    while running:
        action, carry = policy(obs, carry)           # obs [num_boats, policy.obs_size]
        # ... send action (propeller, rudder in [-1, 1]) to the boats ...
        # at a boat's episode start, zero its carry: policy.reset_carry(carry, done)

File format: a magic line, an 8-byte little-endian header length, a JSON header
(observation and action sizes, carry shapes, provenance) and the serialised
``jax.export.Exported``.
"""

from __future__ import annotations

import json
import struct as _struct

import jax
import jax.numpy as jnp
import numpy as np

MAGIC = b"usv-jax policy 1\n"


class ExportedPolicy:
    """A loaded policy: ``policy(obs, carry) -> (action, carry)``."""

    def __init__(self, header: dict, exported):
        self.header = header
        self.obs_size = int(header["obs_size"])
        self.action_size = int(header["action_size"])
        self.carry_shapes = [tuple(s) for s in header["carry_shapes"]]  # per boat
        self._exported = exported

    def initial_carry(self, batch: int) -> tuple:
        """The carry of ``batch`` boats at the start of an episode (zeros)."""
        return tuple(np.zeros((batch, *s), np.float32) for s in self.carry_shapes)

    def reset_carry(self, carry: tuple, reset) -> tuple:
        """``carry`` with the boats where ``reset [B]`` is true set back to the start."""
        reset = np.asarray(reset, bool)
        return tuple(np.where(reset.reshape(-1, *([1] * (c.ndim - 1))), 0.0, c).astype(np.float32) for c in carry)

    def __call__(self, obs, carry: tuple = None):
        obs = jnp.asarray(obs, jnp.float32)
        if obs.ndim != 2 or obs.shape[1] != self.obs_size:
            raise ValueError(f"obs has shape {tuple(obs.shape)}: expected [batch, {self.obs_size}]")
        if carry is None:
            carry = self.initial_carry(obs.shape[0])
        action, carry = self._exported.call(obs, tuple(jnp.asarray(c, jnp.float32) for c in carry))
        return action, tuple(carry)


def load(path: str) -> ExportedPolicy:
    """The policy written by :func:`export`."""
    with open(path, "rb") as f:
        data = f.read()
    if not data.startswith(MAGIC):
        raise ValueError(f"{path} is not a usv-jax policy file (no {MAGIC!r} header)")
    n = _struct.unpack("<Q", data[len(MAGIC) : len(MAGIC) + 8])[0]
    start = len(MAGIC) + 8
    header = json.loads(data[start : start + n].decode())
    return ExportedPolicy(header, jax.export.deserialize(bytearray(data[start + n :])))


def export_params(algo, policy_params, obs_size: int, header: dict | None = None) -> bytes:
    """The policy file's bytes for ``algo.act`` with ``policy_params`` (one seed)."""
    carry_like = algo.init_carry(1)
    leaves, treedef = jax.tree.flatten(carry_like)
    carry_shapes = [list(x.shape[1:]) for x in leaves]

    def act(obs, carry_leaves):
        carry = jax.tree.unflatten(treedef, list(carry_leaves))
        reset = jnp.zeros((obs.shape[0],), bool)  # the caller resets by zeroing the carry
        carry, action = algo.act(policy_params, carry, obs, reset)
        return action, tuple(jax.tree.leaves(carry))

    (b,) = jax.export.symbolic_shape("b")
    obs_spec = jax.ShapeDtypeStruct((b, obs_size), jnp.float32)
    carry_spec = tuple(jax.ShapeDtypeStruct((b, *s), jnp.float32) for s in carry_shapes)
    exported = jax.export.export(jax.jit(act))(obs_spec, carry_spec)
    action_size = int(exported.out_avals[0].shape[1])
    head = dict(
        header or {}, obs_size=obs_size, action_size=action_size, carry_shapes=carry_shapes, jax=jax.__version__
    )
    blob = json.dumps(head).encode()
    return MAGIC + _struct.pack("<Q", len(blob)) + blob + bytes(exported.serialize())


def export(run_dir: str, out: str, seed: int = 0) -> dict:
    """Write the deterministic policy of seed ``seed`` of the run in ``run_dir`` (latest
    checkpoint) to ``out``; returns the file's header."""
    from usv_jax.training.runs import load_run

    cfg, algo, state = load_run(run_dir)
    if not isinstance(seed, int) or not 0 <= seed < cfg.seeds:
        raise ValueError(f"seed={seed!r} is invalid: the run has seeds 0..{cfg.seeds - 1}")
    params = jax.tree.map(lambda x: x[seed], algo.params_of(state))
    from usv_jax.env.observation import observation_size
    from usv_jax.world import scenarios as scn

    n_targets = scn.FAMILIES[scn.family_of(cfg.env.scenario)[0]].n_polygons  # USVEnv's, without its pool
    obs_size = observation_size(cfg.env.obs_mode, cfg.env.n_rays, cfg.env.ray_velocity, cfg.env.target_obs, n_targets)
    header = {
        "algo": cfg.algo,
        "scenario": cfg.env.scenario,
        "seed": seed,
        "run_dir": run_dir,
        "obs_mode": cfg.env.obs_mode,
        "n_rays": cfg.env.n_rays,
        "target_obs": cfg.env.target_obs,
    }
    data = export_params(algo, params, obs_size, header)
    with open(out, "wb") as f:
        f.write(data)
    return load(out).header
