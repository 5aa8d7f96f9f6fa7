#!/usr/bin/env python
"""PPO's minibatch shuffle alone: ``jax.random.permutation(key, n)`` against
``usv_jax.agents.shuffle.permutation`` (the same permutation, from plain-value sorts), at
the batch sizes of the PPO presets (32 steps x 256 and x 1024 boats), and beside them one
key-value sort (what each of jax's rounds is) and one sort of plain uint32 values (what
each radix pass of ours is).  Each side is a
jitted loop of 20 permutations with fresh keys; windows of >= 5 s alternate between the
sides (:func:`usv_jax.bench.timed_windows`), median [range] in ms per permutation; the
two sides' outputs are checked equal first.

    python experiments/bench_shuffle.py [--sizes 8192,32768] [--repeats 5] [--json PATH]
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from usv_jax import machine
from usv_jax.agents import shuffle
from usv_jax.bench import Side, timed_windows
from usv_jax.training.runs import write_json

PER_CALL = 20  # permutations per jitted call


def side(permute, n: int) -> Side:
    def loop(key):
        # Each permutation's first entry feeds the next key, so none can be skipped.
        def body(i, k):
            return jax.random.fold_in(k, permute(jax.random.fold_in(k, i), n)[0])

        return jax.lax.fori_loop(0, PER_CALL, body, key)

    return Side(jax.jit(loop), jax.random.key(0), PER_CALL)


def _bits(key, n):
    return jax.random.bits(key, (n,), jnp.uint32)


def _key_value_sort(key, n):
    return jax.lax.sort_key_val(_bits(key, n), jnp.arange(n, dtype=jnp.int32))[1]


def _plain_sort(key, n):
    return jnp.sort(_bits(key, n))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="8192,32768")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    info = machine.info()
    print(
        f"permutations of n, ms each: median [min-max] of {args.repeats} alternating windows of >= "
        f"{args.seconds:g} s; jax {jax.__version__}, {info.get('cpu')}"
    )
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        key = jax.random.key(1)
        np.testing.assert_array_equal(
            jax.jit(lambda k, n=n: shuffle.permutation(k, n))(key), jax.random.permutation(key, n)
        )
        sides = {
            "jax.random.permutation": side(jax.random.permutation, n),
            "shuffle.permutation": side(shuffle.permutation, n),
            # Why: one key-value sort (a round of jax's) against one sort of plain values.
            "key-value sort": side(_key_value_sort, n),
            "plain uint32 sort": side(_plain_sort, n),
        }
        res = timed_windows(sides, args.seconds, args.repeats)
        # ms per permutation: the fastest window (max rate) gives the min.
        ms = {k: {"median": 1e3 / v["median"], "min": 1e3 / v["max"], "max": 1e3 / v["min"]} for k, v in res.items()}
        for k, v in ms.items():
            print(f"  n={n:6d} {k:24s} {v['median']:6.2f} ms [{v['min']:.2f}-{v['max']:.2f}]")
        ratio = ms["jax.random.permutation"]["median"] / ms["shuffle.permutation"]["median"]
        print(f"  n={n:6d} speed-up {ratio:.2f}x (outputs equal)")
        rows.append({"n": n, "ms": ms, "speedup": ratio, "windows": res})
    if args.json:
        write_json(args.json, {"machine": info, "jax": jax.__version__, "rows": rows})


if __name__ == "__main__":
    main()
