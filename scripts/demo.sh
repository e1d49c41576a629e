#!/usr/bin/env bash
# The main job: set up, record 10 minutes of SUMO traffic on the paper's roundabout,
# add the paper's measurement noise, print a summary and write a picture to out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_env.sh
mkdir -p out
.venv/bin/roundabout record --scenario paper --seconds 600 --seed 1 \
  --out out/tracks.csv --plot out/tracks.png
.venv/bin/roundabout noisify out/tracks.csv --xy-std 0.5 --heading-std 0.5 --seed 1 \
  --out out/noisy.csv
