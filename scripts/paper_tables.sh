#!/usr/bin/env bash
# The evaluation campaign behind the README's tables: every run resumes, so rerunning this script after an
# interruption (or with larger counts) only adds the missing episodes.
# Usage: scripts/paper_tables.sh [OUT] [N_MAIN] [N_ABLATION] [SEEDS] [N_POLICY_ONLY] [N_PLACEMENT]
# (N_MAIN: the main rows and 10 obstacles, whose drop against the main row is a target; N_ABLATION: the rest)
set -euo pipefail
out=${1:-runs/paper}
n=${2:-36}
m=${3:-12}
seeds=${4:-1000-1005}
b=${5:-$m}
p=${6:-$m}
w=${WORKERS:-2}
run() { mgnav eval --scene-seeds "$seeds" --workers "$w" --no-progress "$@"; }
run --task instance-imagenav --episodes "$n" --out "$out/iin-full"
run --task imagenav --episodes "$n" --out "$out/in-full"
run --task instance-imagenav --episodes "$p" --goal-placement depth --out "$out/iin-depth-placement"
run --task imagenav --episodes "$p" --goal-placement depth --out "$out/in-depth-placement"
run --task imagenav --episodes "$p" --goal-placement none --out "$out/in-no-placement"
run --task instance-imagenav --episodes "$p" --goal-placement none --out "$out/iin-no-placement"
run --task instance-imagenav --episodes "$p" --goal-placement local --out "$out/iin-local-placement"
run --task imagenav --episodes "$p" --goal-placement local --out "$out/in-local-placement"
run --task instance-imagenav --episodes "$m" --variant no-adapter --out "$out/iin-no-adapter"
run --task instance-imagenav --episodes "$m" --variant keyframe-only --out "$out/iin-keyframe-only"
run --task instance-imagenav --episodes "$m" --variant object-only --out "$out/iin-object-only"
run --task instance-imagenav --episodes "$n" --obstacles 10 --out "$out/iin-obstacles-10"
run --task instance-imagenav --episodes "$m" --obstacles 5 --out "$out/iin-obstacles-5"
run --task instance-imagenav --episodes "$m" --spacing 2.0 --radius 1.0 --out "$out/iin-d2.0-r1.0"
run --task instance-imagenav --episodes "$m" --spacing 1.5 --radius 0.8 --out "$out/iin-d1.5-r0.8"
run --task instance-imagenav --episodes "$b" --variant policy-only --out "$out/iin-policy-only"
run --task imagenav --episodes "$b" --variant policy-only --out "$out/in-policy-only"
mgnav table "$out" --out "$out/tables.md"
