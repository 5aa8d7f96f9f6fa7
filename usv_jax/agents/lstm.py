"""An LSTM run over a whole sequence at once, with flax ``OptimizedLSTMCell``'s parameters
and arithmetic, and a hand-written backward pass.

Scanning the cell (``nn.scan``) does everything step by step: each step multiplies its
input by the input kernel, and autodiff of the scan accumulates both kernels' gradients
inside the backward loop, one small ``[H, B] x [B, 4H]`` product per step.  Only the
recurrence itself is serial.  :func:`lstm_sequence` therefore

- projects the inputs of all T steps with one ``[T B, D] x [D, 4H]`` matmul;
- scans only ``z_t = xW_t + h_{t-1} W_h`` and the gates;
- in the backward pass (``jax.custom_vjp``), scans only the recurrence
  ``dh_{t-1} = dz_t W_h^T`` (plus the gates' elementwise derivatives), then forms the
  kernel, bias and input gradients each as one matmul or sum over all T B rows.

The result equals the scanned cell to float rounding (the sums run in another order);
``tests/test_agents.py`` checks outputs and gradients against ``nn.scan`` of
``OptimizedLSTMCell``.  ``reset [T, B]`` zeroes the carry before step t where True (an
episode starts there), as the scanned cell in :mod:`usv_jax.agents.networks` does.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

GATES = ("i", "f", "g", "o")  # OptimizedLSTMCell's gate order


def kernels(cell_params) -> tuple:
    """(W_i [D, 4H], W_h [H, 4H], b [4H]) from OptimizedLSTMCell's parameter dict
    (``ii``/``if``/``ig``/``io`` input kernels, ``hi``/``hf``/``hg``/``ho`` recurrent
    kernels with the biases)."""
    w_i = jnp.concatenate([cell_params[f"i{g}"]["kernel"] for g in GATES], -1)
    w_h = jnp.concatenate([cell_params[f"h{g}"]["kernel"] for g in GATES], -1)
    b = jnp.concatenate([cell_params[f"h{g}"]["bias"] for g in GATES], -1)
    return w_i, w_h, b


def lstm_sequence(cell_params, carry, x, reset):
    """``carry`` (c, h) [B, H] each, ``x`` [T, B, D], ``reset`` [T, B] bool ->
    (final carry, hidden states [T, B, H])."""
    w_i, w_h, b = kernels(cell_params)
    keep = 1.0 - reset.astype(x.dtype)[..., None]
    c, h = carry
    (c, h), hs = _lstm(w_i, w_h, b, c, h, x, keep)
    return (c, h), hs


def _forward(w_i, w_h, b, c0, h0, x, keep):
    T, B, D = x.shape
    H = w_h.shape[0]
    xz = (x.reshape(T * B, D) @ w_i).reshape(T, B, 4 * H) + b

    def step(carry, inputs):
        c, h = carry
        xz_t, k = inputs
        c, h = c * k, h * k
        z = xz_t + h @ w_h
        i = jax.nn.sigmoid(z[:, :H])
        f = jax.nn.sigmoid(z[:, H : 2 * H])
        g = jnp.tanh(z[:, 2 * H : 3 * H])
        o = jax.nn.sigmoid(z[:, 3 * H :])
        c_new = f * c + i * g
        tc = jnp.tanh(c_new)
        h_new = o * tc
        return (c_new, h_new), (h_new, (c, h, i, f, g, o, tc))

    (c, h), (hs, saved) = jax.lax.scan(step, (c0, h0), (xz, keep))
    return (c, h), hs, saved


@jax.custom_vjp
def _lstm(w_i, w_h, b, c0, h0, x, keep):
    (c, h), hs, _ = _forward(w_i, w_h, b, c0, h0, x, keep)
    return (c, h), hs


def _lstm_fwd(w_i, w_h, b, c0, h0, x, keep):
    (c, h), hs, saved = _forward(w_i, w_h, b, c0, h0, x, keep)
    return ((c, h), hs), (w_i, w_h, x, keep, saved)


def _lstm_bwd(res, cotangents):
    w_i, w_h, x, keep, (c_prev, h_prev, i, f, g, o, tc) = res
    (dc_T, dh_T), dhs = cotangents
    T, B, D = x.shape
    H = w_h.shape[0]
    w_h_t = w_h.T

    def step(carry, inputs):
        dc, dh = carry
        dh_out, c_p, i, f, g, o, tc, k = inputs
        dh = dh + dh_out
        dc = dc + dh * o * (1.0 - tc * tc)
        dz = jnp.concatenate(
            [dc * g * i * (1.0 - i), dc * c_p * f * (1.0 - f), dc * i * (1.0 - g * g), dh * tc * o * (1.0 - o)], -1
        )
        # The carry entering step t was multiplied by keep[t].
        return (dc * f * k, (dz @ w_h_t) * k), dz

    (dc0, dh0), dz = jax.lax.scan(step, (dc_T, dh_T), (dhs, c_prev, i, f, g, o, tc, keep), reverse=True)
    rows = dz.reshape(T * B, 4 * H)
    d_w_i = x.reshape(T * B, D).T @ rows
    d_w_h = h_prev.reshape(T * B, H).T @ rows
    d_b = rows.sum(0)
    dx = (rows @ w_i.T).reshape(T, B, D)
    return d_w_i, d_w_h, d_b, dc0, dh0, dx, jnp.zeros_like(keep)


_lstm.defvjp(_lstm_fwd, _lstm_bwd)
