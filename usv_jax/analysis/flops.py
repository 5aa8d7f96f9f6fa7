"""FLOPs of a JAX function counted on its jaxpr (:func:`jaxpr_flops`, :func:`flop_bounds`), with every loop
iteration counted: the cost of a training update per environment step, for the benchmarks
and the comparison report."""

from __future__ import annotations

import jax
import numpy as np

# Primitives that move or relabel data without arithmetic: no FLOPs.
_NO_FLOPS = {
    "broadcast_in_dim",
    "reshape",
    "squeeze",
    "expand_dims",
    "transpose",
    "slice",
    "dynamic_slice",
    "dynamic_update_slice",
    "concatenate",
    "pad",
    "gather",
    "scatter",
    "copy",
    "copy_p",
    "convert_element_type",
    "iota",
    "select_n",
    "rev",
    "bitcast_convert_type",
    "device_put",
    "stop_gradient",
    "random_bits",
    "random_seed",
    "random_wrap",
    "random_unwrap",
    "threefry2x32",
    "shift_right_logical",
    "shift_left",
    "and",
    "or",
    "not",
    "xor",
    "eq",
    "ne",
    "lt",
    "le",
    "gt",
    "ge",
    "argmax",
    "argmin",
    "sort",
    "optimization_barrier",
}


def jaxpr_flops(fn, *args, cond: str = "min") -> dict:
    """:func:`count_flops` of ``fn``'s jaxpr for ``args``."""
    return count_flops(jax.make_jaxpr(fn)(*args), cond)


def flop_bounds(fn, *args) -> tuple[dict, dict]:
    """(cheapest, costliest) :func:`count_flops` of ``fn``, traced once."""
    closed = jax.make_jaxpr(fn)(*args)
    return count_flops(closed, "min"), count_flops(closed, "max")


def count_flops(closed_jaxpr, cond: str = "min") -> dict:
    """FLOPs of one call of a function, counted on its (closed) jaxpr, with every ``scan`` body
    counted as often as it runs (XLA's cost analysis counts a loop body once, so a
    training update, made of scans, would read 10-100x too low).  ``matmul``: 2 M N K per
    ``dot_general``; ``elementwise``: one per output element of every arithmetic
    primitive (XLA's convention), data movement and comparisons excluded.  A ``cond``
    counts its cheapest branch with ``cond="min"`` (a lower bound) or its most expensive
    one with ``"max"`` (an upper bound): which runs is known only at run time (the
    rollout's time-out bootstrap runs in steps where some boat times out; SAC's learning
    step once the buffer holds enough, nearly always).  A ``while`` loop, whose trip
    count is not known at trace time, counts its body once and is reported in
    ``while_loops``; ``conds`` counts the conds met."""
    if cond not in ("min", "max"):
        raise ValueError(f"cond={cond!r} is invalid: choose 'min' or 'max'")
    out = {"matmul": 0.0, "elementwise": 0.0, "while_loops": 0, "conds": 0}

    def size(v):
        return float(np.prod(v.aval.shape)) if hasattr(v.aval, "shape") else 1.0

    def walk(jaxpr, times):
        for eq in jaxpr.eqns:
            name = eq.primitive.name
            p = eq.params
            if name == "dot_general":
                (lc, _), _ = p["dimension_numbers"]
                k = float(np.prod([eq.invars[0].aval.shape[d] for d in lc]))
                out["matmul"] += times * 2.0 * size(eq.outvars[0]) * k
            elif name == "scan":
                walk(p["jaxpr"].jaxpr, times * p["length"])
            elif name == "while":
                out["while_loops"] += 1
                walk(p["cond_jaxpr"].jaxpr, times)
                walk(p["body_jaxpr"].jaxpr, times)
            elif name == "cond":
                out["conds"] += 1
                costs = []
                for br in p["branches"]:
                    before = dict(out)
                    walk(br.jaxpr, times)
                    costs.append({k: out[k] - before[k] for k in out})
                    out.update(before)
                pick = min if cond == "min" else max
                best = pick(costs, key=lambda c: c["matmul"] + c["elementwise"])
                for k in out:
                    out[k] += best[k]
            else:
                sub = [v for k, v in p.items() if k in ("jaxpr", "call_jaxpr", "fun_jaxpr")]
                if sub:
                    for j in sub:
                        walk(getattr(j, "jaxpr", j), times)
                elif name not in _NO_FLOPS:
                    out["elementwise"] += times * sum(size(v) for v in eq.outvars)

    walk(closed_jaxpr.jaxpr, 1.0)
    out["total"] = out["matmul"] + out["elementwise"]
    return out
