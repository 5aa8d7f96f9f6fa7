#!/usr/bin/env python
"""How fast this machine runs the matmuls of one LSTM-PPO update, shape by shape, against
the square matmul that ``usv-jax bench train --ceiling`` takes as the ceiling.

Point 2 of the speed work asks the ``lstm_ppo`` preset at 1024 boats for half of that
ceiling.  Its update is a few dozen matmul shapes, most of them thin (a batch of rows
through 64- to 512-wide layers) and one of them serial (the recurrence, 256 or 1024 rows
by 128 x 512, once per time step).  This script times each shape alone, as a chain of
calls (a jitted function whose output is the next call's input), in windows that
alternate with the square matmul (:func:`usv_jax.bench.timed_windows`), and weights each
by its FLOPs in the update: the rate of the update's own matmuls with nothing else in the
program, as a share of the square one, is the most the training's matmul part could reach.

Shapes (rows, contracted, output) and their counts per update, from the optimised HLO of
``ppo.make_algorithm(lstm_ppo preset).update`` at 1024 boats (``as_text()``, the ``dot``
instructions): the rollout's 32 steps on 1024 boats; the learning's 2 epochs x 4
minibatches of 256 boats x 32 steps (8192 rows); ``wgrad`` rows are the weight gradients
(``x^T g``, contracting the rows).

    python experiments/lstm_shapes.py [--seconds 1] [--repeats 3] [--json PATH]
"""

from __future__ import annotations

import argparse
import statistics

import jax
import jax.numpy as jnp

from usv_jax import machine
from usv_jax.bench import Side, matmul_side, timed_windows
from usv_jax.training.runs import write_json

T, B, MB = 32, 1024, 8  # rollout steps, boats, minibatch passes per update (2 epochs x 4)
ROWS = T * B // 4  # rows per minibatch: 256 boats x 32 steps
OBS, EMBED, H, HEAD, RND_H, RND_OUT = 188, 64, 128, 128, 128, 64

# (kind, m, k, n, count per update): "xw" is an [m, k] x [k, n] product; "wgrad" forms a
# [k, n] weight gradient from [m, k] inputs and [m, n] output gradients.
SHAPES = (
    # rollout: 32 steps of 1024 boats
    ("xw", B, OBS, EMBED, T),
    ("xw", B, EMBED, 4 * H, T),
    ("xw", B, H, 4 * H, T),  # the recurrence
    ("xw", B, HEAD, HEAD, 6 * T),  # actor and critic, 3 layers each
    ("xw", B, OBS, RND_H, 2 * T),  # RND predictor and target
    ("xw", B, RND_H, RND_H, 2 * T),
    ("xw", B, RND_H, RND_OUT, 2 * T),
    # learning, forward
    ("xw", ROWS, OBS, EMBED, MB),
    ("xw", ROWS, EMBED, 4 * H, MB),
    ("xw", ROWS // T, H, 4 * H, MB * T),  # the recurrence, 256 rows per step
    ("xw", ROWS, HEAD, HEAD, 6 * MB),
    ("xw", ROWS, OBS, RND_H, 2 * MB),
    ("xw", ROWS, RND_H, RND_H, 2 * MB),
    ("xw", ROWS, RND_H, RND_OUT, 2 * MB),
    # learning, backward: input gradients
    ("xw", ROWS, HEAD, HEAD, 6 * MB),
    ("xw", ROWS, 4 * H, EMBED, MB),
    ("xw", ROWS // T, 4 * H, H, MB * T),  # the recurrence backwards
    ("xw", ROWS, RND_OUT, RND_H, MB),
    ("xw", ROWS, RND_H, RND_H, MB),
    # learning, backward: weight gradients
    ("wgrad", ROWS, HEAD, HEAD, 6 * MB),
    ("wgrad", ROWS, EMBED, 4 * H, MB),
    ("wgrad", ROWS, H, 4 * H, MB),
    ("wgrad", ROWS, OBS, EMBED, MB),
    ("wgrad", ROWS, OBS, RND_H, MB),
    ("wgrad", ROWS, RND_H, RND_H, MB),
    ("wgrad", ROWS, RND_H, RND_OUT, MB),
)


def shape_side(kind: str, m: int, k: int, n: int) -> Side:
    """A chain of one product of the shape (``units`` in GFLOP: its rate is GFLOP/s)."""
    x = jax.random.normal(jax.random.key(0), (m, k), jnp.float32)
    if kind == "xw":
        w = jax.random.normal(jax.random.key(1), (k, n), jnp.float32) / k**0.5
        if n == k:
            return Side(jax.jit(lambda y: y @ w), x, 2e-9 * m * k * n)
        # Back to [m, k] through a product of the same FLOPs and the transposed shape's cost.
        return Side(jax.jit(lambda y: (y @ w) @ w.T / n), x, 4e-9 * m * k * n)
    g = jax.random.normal(jax.random.key(2), (m, n), jnp.float32)
    # x^T g feeds the next call through a scalar, so each call depends on the last.
    return Side(jax.jit(lambda y: y + 1e-12 * jnp.sum(y.T @ g)), x, 2e-9 * m * k * n)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--square", type=int, default=1024, help="the square matmul's size (the ceiling)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    info = machine.info()
    print(
        f"jax {jax.__version__}, {info.get('cpu', '?')}; GFLOP/s, median of {args.repeats} windows "
        f"of >= {args.seconds} s"
    )
    rows, total_flop, total_s = [], 0.0, 0.0
    for kind, m, k, n, count in SHAPES:
        sq = (args.square,) * 3
        w = timed_windows({"shape": shape_side(kind, m, k, n), "square": matmul_side(sq)}, args.seconds, args.repeats)
        ratios = [a / b for a, b in zip(w["shape"]["rates"], w["square"]["rates"])]
        flop = 2.0 * m * k * n * count
        share = statistics.median(ratios)
        total_flop += flop
        total_s += flop / share  # in units of the square matmul's seconds per FLOP
        row = {
            "kind": kind,
            "m": m,
            "k": k,
            "n": n,
            "count": count,
            "mflop_per_update": flop / 1e6,
            "gflops": w["shape"]["median"],
            "square_gflops": w["square"]["median"],
            "share_of_square": share,
            "share_range": [min(ratios), max(ratios)],
        }
        rows.append(row)
        print(
            f"{kind:5s} {m:5d} x {k:3d} x {n:3d}  x{count:4d}  {flop / 1e6:8.1f} MFLOP  "
            f"{row['gflops']:6.1f} GFLOP/s = {share:5.1%} of the square's {row['square_gflops']:.1f}",
            flush=True,
        )
    mix = total_flop / total_s
    print(
        f"the update's matmuls together ({total_flop / (T * B) / 1e6:.2f} MFLOP per env step; "
        f"FLOP-weighted harmonic mean): {mix:.1%} of the square matmul"
    )
    if args.json:
        write_json(
            args.json,
            {
                "machine": info,
                "square": args.square,
                "rows": rows,
                "mflop_per_env_step": total_flop / (T * B) / 1e6,
                "mix_share_of_square": mix,
            },
        )


if __name__ == "__main__":
    main()
