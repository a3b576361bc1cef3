#!/usr/bin/env bash
# How the shipped student (--model pretrained-student) was made from the shipped model (--model pretrained):
# distillation into a student that reads the window as 25 block means and the newest row (docs/bc.md,
# "A student for a robot's computer"), then one DAgger-style round in which the student drives and the
# teacher labels. About 20 minutes on 2 cores. Usage: bash examples/distill_student.sh [OUT]
set -euo pipefail
OUT=${1:-runs/distill}
B=${BIPEDBC:-bipedbc}
mkdir -p "$OUT"
# 1. 600 episodes of the mixed push set driven by the teacher (the operator is only a shadow labeller)
$B collect --episodes 600 --out "$OUT/driven.h5" --dagger-model pretrained --beta 0 --seed 11
# 2. the first student, trained on the teacher's answers to those windows
$B distill --teacher pretrained --data "$OUT/driven.h5" --out "$OUT/student_v3"
# 3. 300 more episodes driven by that student, then the final student on all 900, labelled by the teacher
cp "$OUT/driven.h5" "$OUT/driven2.h5"
$B collect --out "$OUT/driven2.h5" --resume --episodes 900 --dagger-model "$OUT/student_v3" --beta 0 --seed 11
$B distill --teacher pretrained --data "$OUT/driven2.h5" --out "$OUT/student_v4"
# 4. side by side with the teacher on the quick suite, paired by push and evaluation seed
$B evaluate --controllers bc --model "$OUT/student_v4" --quick --out "$OUT/eval_student_v4"
$B evaluate --controllers bc --model pretrained --quick --out "$OUT/eval_teacher"
python examples/compare_models.py "$OUT/eval_teacher/results.json" "$OUT/eval_student_v4/results.json" \
    --names teacher,student
# 5. the full suite (10 evaluation seeds; 35 min): docs/results/student_full.json, compared with
#    docs/results/pretrained_full.json in docs/results/student_vs_teacher.md
# bipedbc evaluate --controllers frc,frc_i,bc,teleop --model pretrained-student --out runs/eval_student_full
