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

Shapes (rows, contracted, output) and their counts per update (:func:`update_shapes`)
follow the preset's config; they are those of the ``dot`` instructions in the optimised
HLO of ``ppo.make_algorithm(lstm_ppo preset).update`` (``as_text()``): at 1024 boats the
rollout's 32 steps on 1024 boats and the learning's 2 epochs x 4 minibatches of 256 boats
x 32 steps (8192 rows); ``wgrad`` rows are the weight gradients (``x^T g``, contracting
the rows).

    python experiments/lstm_shapes.py [--boats 1024] [--seconds 1] [--repeats 3] [--json PATH]
"""

from __future__ import annotations

import argparse
import statistics

import jax
import jax.numpy as jnp

from usv_jax import machine
from usv_jax.agents import curiosity
from usv_jax.bench import Side, matmul_side, timed_windows
from usv_jax.training import config as C
from usv_jax.training.runs import write_json


def update_shapes(agent, obs_size: int, boats: int) -> list:
    """(kind, m, k, n, count per update) of the matmuls of one update of PPO config ``agent``
    (its LSTM network and RND) at ``boats`` boats: "xw" is an [m, k] x [k, n] product,
    "wgrad" forms a [k, n] weight gradient from [m, k] inputs and [m, n] output gradients.
    Identical shapes within a phase are one row; the heads' 2-wide output layers are left
    out (under 1% of the FLOPs)."""
    T, passes = agent.rollout_len, agent.epochs * agent.minibatches
    mb_boats = boats // agent.minibatches
    rows = T * mb_boats  # per minibatch
    H, E, gates = agent.lstm_size, agent.embed, 4 * agent.lstm_size
    heads = 2 * list(zip((H, *agent.hidden[:-1]), agent.hidden))  # actor and critic
    rnd_net = curiosity.RNDNet()
    rnd = list(zip((obs_size, *rnd_net.hidden), (*rnd_net.hidden, rnd_net.features)))  # predictor (= target)

    def rows_of(kind, m, count, kn):
        """One row per distinct (k, n) of ``kn``, its count times how often it occurs."""
        return [(kind, m, k, n, count * kn.count((k, n))) for k, n in dict.fromkeys(kn)]

    cell = [(obs_size, E), (E, gates)]
    return [
        # rollout: T steps of every boat (the recurrence once per step)
        *rows_of("xw", boats, T, [*cell, (H, gates)]),
        *rows_of("xw", boats, T, heads),
        *rows_of("xw", boats, 2 * T, rnd),  # predictor and target
        # learning, forward
        *rows_of("xw", rows, passes, cell),
        *rows_of("xw", mb_boats, passes * T, [(H, gates)]),  # the recurrence, per step
        *rows_of("xw", rows, passes, heads),
        *rows_of("xw", rows, 2 * passes, rnd),
        # learning, backward: input gradients (the predictor's first layer needs none)
        *rows_of("xw", rows, passes, [*heads, (gates, E)]),
        *rows_of("xw", mb_boats, passes * T, [(gates, H)]),
        *rows_of("xw", rows, passes, [(n, k) for k, n in rnd[:0:-1]]),
        # learning, backward: weight gradients
        *rows_of("wgrad", rows, passes, [*heads, (E, gates), (H, gates), (obs_size, E)]),
        *rows_of("wgrad", rows, passes, rnd),
    ]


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
    ap.add_argument("--boats", type=int, default=1024)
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
    cfg = C.preset("lstm_ppo")
    env, _ = cfg.env.make()
    env_steps = cfg.agent.rollout_len * args.boats  # per update
    square = matmul_side((args.square,) * 3)
    rows, total_flop, total_s = [], 0.0, 0.0
    for kind, m, k, n, count in update_shapes(cfg.agent, env.observation_size, args.boats):
        w = timed_windows({"shape": shape_side(kind, m, k, n), "square": square}, args.seconds, args.repeats)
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
        f"the update's matmuls together ({total_flop / env_steps / 1e6:.2f} MFLOP per env step; "
        f"FLOP-weighted harmonic mean): {mix:.1%} of the square matmul"
    )
    if args.json:
        write_json(
            args.json,
            {
                "machine": info,
                "square": args.square,
                "boats": args.boats,
                "rows": rows,
                "mflop_per_env_step": total_flop / env_steps / 1e6,
                "mix_share_of_square": mix,
            },
        )


if __name__ == "__main__":
    main()
