#!/usr/bin/env bash
# Regenerate the pictures of the docs (doc/figures/*.png, *.gif) with the commands that make them:
# `make docs-figures`.  Run inside tools/with_ros.sh (demo starts the nodes).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
out=doc/figures
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$out"
python3 -m twbmr_ros.apps.demo --output "$work/demo"
cp "$work/demo/demo.png" "$out/demo.png"
# the README's screenshot of the view page: the demo's bag replayed in headless Chromium
python3 tools/view_screenshot.py --bag "$work/demo/demo_bag" --output "$out/view.png"
python3 -m twbmr_ros.apps.reproduce_paper --output "$work/paper"
cp "$work/paper/fig4.png" "$work/paper/fig5.png" "$out/"
python3 tools/step_responses.py --output "$out/step_responses.png"
python3 -m twbmr_ros.apps.sweep --output "$work/sweep" --preset inertia --preset length_mass
cp "$work/sweep/sweep_inertia.png" "$work/sweep/sweep_length_mass.png" "$out/"
python3 tools/spin_push_animation.py --output "$out/spin_push.gif"
# Standing on a slope (no spin, no push): where it holds, over slope x body mass.
python3 -m twbmr_ros.apps.sweep --output "$work/slope" --preset slope_mass --spin-rate 0 \
    --impulse 0 > "$work/slope.txt"
cat "$work/slope.txt"
cp "$work/slope/sweep_slope_mass.png" "$out/"
grep 'steepest slope held' "$work/slope.txt" > "$out/sweep_slope_mass.txt"
# The steepest slope held with realistic.yaml's sensors, estimator and motors (and without):
# the two nodes' lockstep loop, started upright at rest, slope by slope.
python3 tools/slope_limit.py --slopes 0.2 0.4 0.02 > "$work/slope_limit.txt"
python3 tools/slope_limit.py --slopes 0.2 0.4 0.02 --sensors exact >> "$work/slope_limit.txt"
cat "$work/slope_limit.txt"
cp "$work/slope_limit.txt" "$out/slope_limit.txt"
# A hard stop from 1 m/s over mu: where the wheels begin to slip, and where it falls.
python3 -m twbmr_ros.apps.sweep --output "$work/friction" --preset friction_stop \
    > "$work/friction.txt"
cat "$work/friction.txt"
cp "$work/friction/sweep_friction_stop.png" "$out/"
grep 'lowest friction without slip' "$work/friction.txt" > "$out/sweep_friction_stop.txt"
python3 tools/identification_run.py --output "$out"
python3 tools/traction_friction.py --output "$out/traction_friction.txt"
echo "wrote $out/{demo,view,fig4,fig5,step_responses,sweep_inertia,sweep_length_mass}.png," \
  "$out/{sweep_slope_mass,sweep_friction_stop,identification}.png, $out/spin_push.gif," \
  "$out/{sweep_slope_mass,sweep_friction_stop,slope_limit,traction_friction}.txt"
