#!/usr/bin/env python
"""Where a policy left its stand-on course in the Imazu cases, from the tracks an
evaluation saved (``eval_imazu_tracks.npz``: own ship's positions per seed, step and case).

The targets of the ``imazu`` suite sail straight at constant speed
(:mod:`usv_jax.world.imazu`), so their tracks follow from the case table; own ship's
heading is taken as her course over ground (the positions' central differences), which
differs from the heading the checks read by her drift angle (a degree or two in a turn), so
a verdict near a threshold may differ from ``eval_imazu.json``'s (on the 4M LSTM-PPO
piece's tracks the episode verdicts agree in 105 of 110; the other 5, in cases 19 and 21,
are breaks within a step of the threshold that this reading calls compliant).  For every target the
encounter is classified and latched as the env does (:mod:`usv_jax.world.colreg`), judged
by :func:`usv_jax.world.colreg.compliance`, and for a stand-on or overtaken encounter the
first step the course is more than ``stand_on_tolerance`` off its entry value is printed
with the range then (Rule 17(a) holds only while the range is at least ``extremis_range``).

    python experiments/imazu_stand_on_drift.py \
        experiments/results/colreg/<piece>/colreg_converging/lstm_ppo/eval_imazu_tracks.npz --cases 11,16,19
"""

from __future__ import annotations

import argparse

import numpy as np

from usv_jax.world import colreg, imazu


def encounters(track, k: int, dt: float, params: colreg.ColregParams) -> list:
    """One line per target of Imazu case ``k`` sailed along ``track`` [T, 2] (NaN after the
    episode's end), control period ``dt`` [s]."""
    track = np.asarray(track, np.float64)
    track = track[: np.flatnonzero(np.isfinite(track[:, 0])).max() + 1]
    velocity = np.gradient(track, dt, axis=0)
    psi, speed = np.arctan2(velocity[:, 1], velocity[:, 0]), np.linalg.norm(velocity, axis=1)
    c, t = imazu.case(k), np.arange(len(track)) * dt
    lines = []
    for j, ((x0, y0, psi_ts), v) in enumerate(zip(c["ts_start"], c["ts_speed"])):
        v_ts = v * np.array([np.cos(psi_ts), np.sin(psi_ts)])
        p_ts = np.array([x0, y0]) + t[:, None] * v_ts
        g = colreg.geometry(track, psi, velocity, p_ts, np.full(len(t), psi_ts), np.broadcast_to(v_ts, p_ts.shape))
        g = {name: np.asarray(value) for name, value in g.items()}
        kinds, latched, previous = np.asarray(colreg.classify(g, params)), [], np.int32(colreg.NONE)
        for i in range(len(t)):
            step = {name: value[i] for name, value in g.items()}
            previous = colreg.latch(previous, kinds[i], colreg.passed(step, previous))
            latched.append(int(previous))
        kind, entry = colreg.encounter_entry(np.array(latched))
        verdict = colreg.compliance(kind, psi, speed, g["range"], entry, params)
        line = (
            f"target {j}: {colreg.ENCOUNTERS[kind]} from {entry * dt:.1f} s at {g['range'][entry]:.1f} m, "
            f"{verdict['violation'] or 'compliant'}, closest {verdict['min_distance']:.1f} m"
        )
        if kind in (colreg.STAND_ON, colreg.OVERTAKEN):
            turn = np.degrees(np.asarray(colreg.wrap(psi[entry:] - psi[entry])))
            off = np.flatnonzero(np.abs(turn) > np.degrees(params.stand_on_tolerance))
            if off.size:
                i = entry + off[0]
                line += f"; course left at {i * dt:.1f} s, {g['range'][i]:.1f} m off, by {turn[off[0]]:+.0f} deg"
        lines.append(line)
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tracks", help="an eval_imazu_tracks.npz")
    ap.add_argument("--cases", default=",".join(str(k) for k in imazu.CASES), help="comma-separated case numbers")
    ap.add_argument("--dt", type=float, default=0.5, help="the control period the tracks were saved at [s]")
    args = ap.parse_args()
    tracks = np.load(args.tracks)["tracks"]  # [seeds, T, cases, 2]
    params = colreg.ColregParams()
    for seed in range(tracks.shape[0]):
        for k in (int(c) for c in args.cases.split(",")):
            for line in encounters(tracks[seed, :, k - 1], k, args.dt, params):
                print(f"seed {seed} case {k} {line}")


if __name__ == "__main__":
    main()
