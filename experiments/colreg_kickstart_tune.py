#!/usr/bin/env python
"""Kickstarted LSTM-PPO on the validation suite: how the imitation weight should fall.

Trains the traffic study's ``colreg_kickstart`` piece for LSTM-PPO (``colreg_study.py``:
the study's overrides, the COLREG reward terms and ``agent.teacher=colreg_pilot``) with
2 validation seeds (100 and 101, vmapped) and each ``agent.teacher_anneal`` of
``--anneals``, and evaluates each on ``colreg_mixed_val`` (never on a test suite).  The
weight starts at ``teacher_coef`` (1) and falls linearly to 0 at ``teacher_anneal`` of the
run: 0.5 is the default the study's first kickstart piece used; 100 holds it (it falls by
1% over the run).

Result (2026-12-21, 2-core AMD EPYC, 7 min per value; the eval.json files are in
``results/colreg/tuning_kickstart/``), ``colreg_mixed_val``: 0.5: success 0.85, near miss
0.33, compliance 0.520 (head-on 0.75, give-way 0.75, stand-on 0.0); 100: success 0.94,
near miss 0.09, compliance 0.635 (head-on, give-way and overtaking 1.0, stand-on 0.0).
The held weight is the study's ``colreg_kickstart_held``.

On ``colreg_converging`` with the held weight (2026-12-22; 9 min per value; the runs' eval
files in ``results/colreg/tuning_kickstart_converging/``), passed-and-compliant episodes
over ``colreg_converging_val`` + ``colreg_mixed_val`` (mean of the 2 seeds):
``agent.teacher_coef`` 1: 36.5, 5: 36.5; ``env.steering=course``: 38.0 (stand-on
compliance 0.00-0.04 in all three; the pilot: 44).
The plan teacher in place of the pilot (``--setting colreg_kickstart_plans_converging
--field agent.teacher_coef --values 1``; files in ``tuning_kickstart_converging/plans_coef_1/``):
13.0 (success 0.67 / 0.71, collisions 0.33 / 0.29).
``--field env.target_obs --values ais_encounter_heading`` (files in
``tuning_kickstart_converging/target_obs_heading/``): 38.0 (stand-on 0.04 / 0.00).
``--field agent.teacher_coef --values 50`` (imitation dominating; files in
``tuning_kickstart_converging/coef_50/``, 2026-12-22): 36.0 (18.5 + 17.5; stand-on 0.03 /
0.00); ``--field agent.teacher --values colreg_pilot_rule17`` (the stand-on-first pilot,
51 where the default pilot has 44; files in ``tuning_kickstart_converging/teacher_rule17/``):
37.5 (19.5 + 18.0; success 0.78 / 0.92; stand-on 0.01 / 0.00, where that teacher has 0.22 /
0.22); both (``--setting colreg_kickstart_held_converging_rule17 --field
agent.teacher_coef --values 50``; files in ``tuning_kickstart_converging/rule17_coef_50/``):
37.5 (19.5 + 18.0; stand-on 0.04 / 0.00): neither the weight nor the better teacher
teaches the student to stand on (the imitation loss is still falling at the end of the
run: experiments/COLREG_STUDY.md).  Twice the epochs (``--setting
colreg_kickstart_held_converging_rule17 --field agent.epochs --values 4``; files in
``tuning_kickstart_converging/rule17_epochs_4/``): 38.5 (19.5 + 19.0; stand-on 0.05 /
0.02; imitation loss 0.078 at the end, against 0.101 with 2 epochs).
Every broken rule ending the training episode as a failure (``--field env.end_on_violation
--values true``; files in ``tuning_kickstart_converging/end_on_violation/``, 2026-12-23, 9 min
here): 37.5 (20.5 + 17.0; success 0.77 / 0.91, collisions 0.22 / 0.09; stand-on 0.04 / 0.00);
with the stand-on-first pilot as teacher (``--setting colreg_kickstart_held_converging_rule17
--field env.end_on_violation --values true``; files in
``tuning_kickstart_converging/rule17_end_on_violation/``): 35.5 (19.0 + 16.5; stand-on 0.04 /
0.00), against 37.5 without the constraint.
Each target's range, TCPA and DCPA in the list (``--field env.target_obs --values
ais_encounter_heading_cpa``; files in ``tuning_kickstart_converging/target_obs_cpa/``,
2026-12-24, 12 min here): 37.0 (19.5 + 17.5; stand-on 0.04 / 0.00), against 38.0 with the
heading entry alone; the imitation weighted 10 times on stand-on steps with the
stand-on-first pilot (``--setting colreg_kickstart_held_converging_rule17 --field
agent.teacher_stand_on_weight --values 10``; files in
``tuning_kickstart_converging/rule17_stand_on_weight_10/``, 10 min): 34.5 (18.5 + 16.0;
stand-on 0.03 / 0.02), against 37.5 unweighted; with the heading entry as well (``--also
env.target_obs=ais_encounter_heading``; files in ``rule17_stand_on_weight_10_heading/``):
35.5 (stand-on 0.04 / 0.02).  Eight epochs of eight minibatches (``--setting
colreg_kickstart_held_converging_rule17 --field agent.epochs --values 8 --also
agent.minibatches=8``; files in ``rule17_epochs_8_minibatches_8/``, 20 min): 38.5 (21.5 +
17.0; stand-on 0.11 / 0.02, the imitation loss at the end 0.059 / 0.073); sixteen of sixteen
(``--values 16 --also agent.minibatches=16``; files in ``rule17_epochs_16_minibatches_16/``,
38 min): 36.0 (stand-on 0.07 / 0.02; the imitation loss rising from 0.073 to 0.10 as the
update's approximate KL grows to about 1.0).  Eight of eight with Rule 17(b)'s switch in the
target list (``--setting colreg_kickstart_held_converging_rule17 --field env.target_obs --values
ais_encounter_heading_cpa_extremis --also agent.epochs=8 agent.minibatches=8``; files in
``rule17_epochs_8_extremis/``, 2026-12-24, 19 min): 43.0 (25 + 18; success 0.96, 0.90 / 0.98,
0.92; stand-on 0.24, 0.14 / 0.04, 0.04), the first setting above the bar (39.5), trained as
the study's piece ``colreg_kickstart_held_converging_extremis``.
That piece with every broken rule ending the training episode (``--setting
colreg_kickstart_held_converging_extremis --field env.end_on_violation --values true``; files
in ``extremis_end_on_violation/``, 19 min): 41.5 (22.5 + 19.0; success 0.80, 0.78 / 0.94,
0.96, collisions 0.14, 0.16 / 0.04, 0.02; stand-on 0.19, 0.08 / 0.08, 0.09), under 43.0.
PPO with the piece's setting (``--algo ppo --setting colreg_kickstart_held_converging_extremis
--field agent.teacher_coef --values 1``, the default weight; files in ``ppo_extremis/``, 10 min):
40.5 (22.0 + 18.5; success 0.84, 0.82 / 0.94, 0.94; collisions 0.12, 0.16 / 0.02, 0.06;
stand-on 0.08, 0.11 / 0.04, 0.05), run after its test-suite piece, for the record.
The piece's setting with the imitation weighted 10 times on stand-on steps (``--setting
colreg_kickstart_held_converging_extremis --field agent.teacher_stand_on_weight --values 10``;
files in ``extremis_stand_on_weight_10/``, 19 min): 45.0 (25.0 + 20.0; success 0.86, 0.86 /
0.94, 0.94; collisions 0.14, 0.10 / 0.04, 0.04; stand-on 0.26, 0.19 / 0.08, 0.05), above the
piece's 43.0: the study's piece ``colreg_kickstart_held_converging_extremis_sow``.  The weight
30 (``--values 30``, the same command; files in ``extremis_stand_on_weight_30/``, 2026-12-24,
19 min): 44.5 (25.5 + 19.0; success 0.80, 0.88 / 0.92, 0.86; collisions 0.14, 0.04 / 0.04,
0.08; stand-on 0.25, 0.19 / 0.05, 0.04), under 45.0: not picked.
The weight 10 with the course autopilot in place of the rudder
(``--setting colreg_kickstart_held_converging_extremis_sow --field env.steering --values course``; files in
``extremis_sow_course/``, 2026-12-24, 14 min): 40.0 (22.5 + 17.5; success 0.92, 0.92 / 0.98, 0.96;
collisions 0.08, 0.08 / 0.02, 0.00; stand-on 0.18, 0.21 / 0.00, 0.00), safer but less compliant: not picked.
Three times the imitation weight with it (``--field agent.teacher_coef --values 3``; files in
``extremis_sow_coef_3/``, 13 min): 44.5 (25.5 + 19.0; success 0.86, 0.88 / 0.92, 0.92; collisions
0.12, 0.08 / 0.06, 0.04; stand-on 0.30, 0.22 / 0.10, 0.04): not picked.  Within one setting the
two seeds' totals differ by up to 5 (sow 30: 47 and 42; the course: 42 and 38), so the
differences of 0.5-1.0 among these last settings are within the seeds' spread.
Half the training pool's give-way targets yielding (``--field env.target_yield --values 0.5``;
files in ``extremis_sow_yield_0.5/``, 2026-12-24, 14 min; the validation suites never yield):
46.5 (25.0 + 21.5; success 0.92, 0.88 / 0.92, 0.98; collisions 0.04, 0.08 / 0.06, 0.02;
stand-on 0.22, 0.19 / 0.09, 0.09), above 45.0 by the pick rule, if by less than the seeds'
spread: the study's piece ``colreg_kickstart_held_converging_extremis_sow_yield``.
Its pieces did worse on the test suites than the weight 10's, so the three picks were sailed
again with the next pair of seeds (``--seed 102``, the same commands; files in
``seeds_102_103/``, 2026-12-24, 7-9 min each): the switch's setting 39.5 (against 43.0 with seeds
100-101), the weight 10 47.5 (45.0), yielding targets 43.5 (46.5).  Over the four seeds: 41.25,
46.25 and 45.0, so the weight 10 leads and yielding targets fall behind it, as on ``imazu``
(passed and compliant, LSTM-PPO's IQM: 14.7, 16.0, 14.0).  A pair of seeds moves a setting's
total by 2.5-3.5 here: two seeds cannot rank settings 1.5 apart.  The weight 30 and three
times the imitation weight with seeds 102-103 (files in ``seeds_102_103/``): 45.0 and 43.5,
over four seeds 44.75 and 44.0, under the weight 10's 46.25.
From here a setting is sailed with both pairs and picked when its four-seed mean passes the
best so far (46.25).  The weight 10 on 512 training scenarios instead of 64 (``--setting
colreg_kickstart_held_converging_extremis_sow --field env.pool_size --values 512``, then
``--seed 102``; files in ``extremis_sow_pool_512/`` and ``seeds_102_103/extremis_sow_pool_512/``,
2026-12-24, 12 min each): 45.5 (25.0 + 20.5) and 48.5 (27.0 + 21.5), four seeds 47.0, with
fewer collisions: the study's piece ``colreg_kickstart_held_converging_extremis_sow_pool512``.
The same on 2,048 scenarios (``--values 2048``; files in ``extremis_sow_pool_2048/`` and
``seeds_102_103/extremis_sow_pool_2048/``, 20 min each): 46.0 (24.5 + 21.5) and 47.5 (26.0 +
21.5), four seeds 46.75, under 47.0: not picked.
The 512 scenarios trained for 4,000,000 env steps per seed (``--setting
colreg_kickstart_held_converging_extremis_sow_pool512 --field agent.total_steps --values
4000000``, both pairs; files in ``extremis_sow_pool_512_steps_4m/`` and
``seeds_102_103/extremis_sow_pool_512_steps_4m/``, 24 min each): 47.0 (25.5 + 21.5) and 48.0
(27.0 + 21.0), four seeds 47.5 against 47.0: the study's piece
``colreg_kickstart_held_converging_extremis_sow_pool512_4m``.
That piece with the stand-on-first pilot giving way only within 20 m while it stands on
for another target (``--setting colreg_kickstart_held_converging_extremis_sow_pool512_4m --field
agent.teacher --values colreg_pilot_rule17_late``, both pairs; files in
``extremis_sow_pool_512_4m_teacher_rule17_late/`` and ``seeds_102_103/...``, 2026-12-25, 23 min
each): 48.0 (26.5 + 21.5) and 50.5 (28.5 + 22.0), four seeds 49.25 against 47.5: the study's
piece ``colreg_kickstart_held_converging_extremis_sow_pool512_4m_late``.
The same with that pilot's yaw damped 4 times while it holds a stand-on course
(``--values colreg_pilot_rule17_late_damped``, both pairs; files in
``extremis_sow_pool_512_4m_teacher_rule17_late_damped/`` and ``seeds_102_103/...``,
2026-12-25, 38 min with the test suite beside it, then 20 min alone): 49.0 (26.5 + 22.5) and
49.5 (26.5 + 23.0), four seeds 49.25, equal to the bar (the late pilot's 49.25): not picked.
Seeking the goal clear of every target instead (``--values colreg_pilot_rule17_late_clear``;
files in ``extremis_sow_pool_512_4m_teacher_rule17_late_clear/`` and ``seeds_102_103/...``,
17 min each alone): 49.5 (26.5 + 23.0) and 51.0 (28.5 + 22.5), four seeds 50.25 against
49.25: the study's piece ``colreg_kickstart_held_converging_extremis_sow_pool512_4m_late_clear``.
The slow-holding pilot (``--values colreg_pilot_rule17_late_slow``, 58 of 100 where the clear
one has 56; files in ``extremis_sow_pool_512_4m_teacher_rule17_late_slow/`` and
``seeds_102_103/...``, 2026-12-25, 27 min with a test beside it, then 23 min alone): 50.0
(27.0 + 23.0; success 0.78, 0.84 / 0.96, 0.92) and 50.5 (28.0 + 22.5; collisions 0.12, 0.08
on ``colreg_converging_val``), four seeds 50.25, equal to the bar (50.25): not picked.
The band pilot (``--values colreg_pilot_rule17_late_band``, 60 of 100; files in
``extremis_sow_pool_512_4m_teacher_rule17_late_band/`` and ``seeds_102_103/...``, 21 and 22
min alone): 48.0 (24.0 + 24.0; success 0.96, 0.92 / 0.92, 0.98; stand-on compliance 0.27,
0.11 / 0.24, 0.18) and 50.5 (27.0 + 23.5), four seeds 49.25 against 50.25: not picked.  The
teacher's four more episodes on the validation suites did not reach its students.

    python experiments/colreg_kickstart_tune.py --out runs/kick_val

Other settings and fields the same way: ``--setting`` (a key of ``colreg_study.REWARDS``,
trained on its family), ``--field`` and ``--values`` (the values tried), ``--also`` (further
overrides, the same for every value), ``--algo`` (``lstm_ppo``, the default, or ``ppo``), ``--suites``
(validation suites only; the first one is evaluated during training, the others after),
``--seed`` (the first of the two training seeds, 100 by default: another pair measures how
far a setting's score moves with its seeds; a pair other than 100-101 writes to
``<field>_<value>_seeds_<seed>_<seed + 1>``, so the same ``--out`` holds both pairs):

    python experiments/colreg_kickstart_tune.py --out runs/coef_val --setting colreg_kickstart_held_converging \
        --field agent.teacher_coef --values 1,4 --suites colreg_converging_val,colreg_mixed_val
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(__file__))
import colreg_study  # noqa: E402
import protocol  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/kick_val")
    ap.add_argument("--setting", default="colreg_kickstart", choices=colreg_study.TEACHER_REWARDS)
    ap.add_argument("--field", default="agent.teacher_anneal", help="the override varied")
    ap.add_argument("--values", default="0.5,100", help="comma-separated values of --field")
    ap.add_argument("--suites", default="colreg_mixed_val", help="comma-separated validation suites")
    ap.add_argument("--also", nargs="*", default=[], help="further overrides for every value (key=value)")
    ap.add_argument("--algo", default="lstm_ppo", choices=colreg_study.KICKSTART_ALGOS)
    ap.add_argument("--seed", type=int, default=100, help="the first of the 2 training seeds (100 and up)")
    args = ap.parse_args()
    if args.seed < 100:
        raise SystemExit(f"--seed={args.seed}: validation runs train seeds 100 and up (the study's pieces train 0-4)")
    suites = args.suites.split(",")
    if any(not s.endswith("_val") for s in suites):
        raise SystemExit(f"--suites={args.suites}: validation suites (*_val) only")
    algo = args.algo
    sets = colreg_study.piece_overrides(args.setting, algo)
    name = args.field.split(".")[-1].removeprefix("teacher_")
    for value in args.values.split(","):
        pair = "" if args.seed == 100 else f"_seeds_{args.seed}_{args.seed + 1}"
        out = os.path.join(args.out, f"{name}_{value}{pair}")
        cmd = [
            *(sys.executable, "-m", "usv_jax.cli", "train", "--algo", algo),
            *("--scenario", colreg_study.train_scenario(args.setting)),
            *("--seeds", "2", "--seed", str(args.seed)),
            *("--total-steps", str(protocol.TOTAL_STEPS), "--eval-every", "0"),
            *("--eval-suite", suites[0], "--out", out),
            *("--set", *sets, *args.also, f"{args.field}={value}"),
        ]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)
        for suite in suites[1:]:
            subprocess.run([sys.executable, "-m", "usv_jax.cli", "eval", out, "--suite", suite], check=True)


if __name__ == "__main__":
    main()
