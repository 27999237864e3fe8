#!/usr/bin/env bash
# The search behind GANQLearning's default discriminator-term settings (unconditional prior).
# Validation maps only: map seeds 101-115 x agent seeds 0, 1 (the acceptance maps, map seeds 1-20,
# are never used here). Each line writes one JSON of every run's figures; QLearning's runs are made
# once (qlearning.json) and reused as the baseline of every setting.
set -euo pipefail
cd "$(dirname "$0")/../../.."
out=benchmarks/results/defaults_search
py=${PYTHON:-.venv/bin/python}
common=(--map-seeds 101-115 --seeds 0,1 --timesteps 100000)
[ -f "$out/qlearning.json" ] || "$py" benchmarks/bench_defaults.py "${common[@]}" --skip-gan --out "$out/qlearning.json" | tee "$out/qlearning.txt"
run() { name=$1; shift; [ -f "$out/$name.json" ] || "$py" benchmarks/bench_defaults.py "${common[@]}" --baseline "$out/qlearning.json" --out "$out/$name.json" "$@" | tee "$out/$name.txt"; }
run step0.1 --gan-kwargs '{"prior_update": "pair", "prior_max_step": 0.1}'
run step0.01_anneal0.5 --gan-kwargs '{"prior_update": "pair", "prior_max_step": 0.01, "prior_anneal_fraction": 0.5}'
run step0.1_anneal0.5 --gan-kwargs '{"prior_update": "pair", "prior_max_step": 0.1, "prior_anneal_fraction": 0.5}'
run step0.01 --gan-kwargs '{"prior_update": "pair", "prior_max_step": 0.01}'
# The first prior_anneal_fraction scaled beta only; under a bound that the saturated discriminator's
# raw step always exceeds, that left the bounded step unchanged (step0.01 and step0.01_anneal0.5 are
# identical, run for run). The fade now scales the bound too; these rows are the fixed fade.
run step0.01_fade0.5 --gan-kwargs '{"prior_update": "pair", "prior_max_step": 0.01, "prior_anneal_fraction": 0.5}'
run step0.1_fade0.5 --gan-kwargs '{"prior_update": "pair", "prior_max_step": 0.1, "prior_anneal_fraction": 0.5}'
