#!/usr/bin/env bash
# The main job: set up, then run two minutes of SUMO traffic on the paper's roundabout
# through the whole prediction stack (noisy sensor -> map-aided UKF tracker -> online
# CHAMP -> 3 s forecasts), print a summary, write out/demo.png and an episode of the
# scripted agent in the environment (out/episode.gif). Also records ten
# minutes of ground truth and its noisy measurements (out/tracks.csv, out/noisy.csv) for
# the other commands and scripts.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_env.sh
mkdir -p out
.venv/bin/roundabout demo --scenario paper --seconds 120 --seed 1 --out out/demo.png
.venv/bin/roundabout record --scenario paper --seconds 600 --seed 1 \
  --out out/tracks.csv --plot out/tracks.png
.venv/bin/roundabout noisify out/tracks.csv --xy-std 0.5 --heading-std 0.5 --seed 1 \
  --out out/noisy.csv
