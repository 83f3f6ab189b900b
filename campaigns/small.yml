# A small grid campaign: a minute on 2 cores. python -m evaluate campaign campaigns/small.yml
# Format: docs/scaleout.md. 2 conditions x (2 failures x 2 lanes x 2 frequencies x 1 amplitude
# x 2 tolerance draws + spring rupture x 2 lanes x 2 draws + 4 healthy) = 48 flights.
name: small
description: residual and force_fight on a small OMF grid, two hinge-moment conditions
kind: grid
monitors: [residual, force_fight]
seed: 7
shard_size: 6
format: csv
flight:                          # ScenarioGenerator settings shared by every condition
  duration_s: 4.0
  segment_duration_range_s: [0.3, 1.5]
conditions:                      # name -> ScenarioGenerator settings laid over `flight`
  light_load: {hm_gain_range_inlbf_per_deg: [0.0, 100.0], gust_probability: 0.0}
  heavy_load: {hm_gain_range_inlbf_per_deg: [400.0, 600.0], hm_offset_range_inlbf: [-3000.0, 3000.0]}
grid:
  failures: [electrical_liquid, lvdt_solid, spring_rupture]
  lanes: [1, 2]
  frequencies_hz: [3.0, 30.0]
  amplitudes:                    # per failure (mA for electrical, in for LVDT); spring rupture has none
    electrical_liquid: [4.0]
    lvdt_solid: [0.05]
  waveforms: [sine]
  onsets_s: [1.0]
  tolerance_draws: 2
  healthy_flights: 4
summary:
  group_by: [[], [kind], [condition], [kind, frequency_hz]]
execution:                       # defaults for where it runs; the command line overrides them
  backend: local
