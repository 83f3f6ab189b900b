# Monte-Carlo campaign: flights drawn from the default scenario generator (the dev suite's
# distribution: half healthy, OMF type/lane/onset/frequency/amplitude/waveform, tolerances, noise),
# 2 x 500 flights under two tolerance scales: 1,000 flights x (every built-in monitor + keep),
# ~6,000 monitor-flights of 10 s, ~35 CPU-minutes (~20 min on 2 free cores).
name: monte_carlo
description: the dev distribution at nominal and doubled tolerances
kind: monte_carlo
monitors: all
seed: 11
flights: 500                     # per condition
shard_size: 25
format: csv
conditions:
  tolerance_x1: {tolerance_scale: 1.0}
  tolerance_x2: {tolerance_scale: 2.0}
summary:
  group_by: [[], [kind], [condition]]
