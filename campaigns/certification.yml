# Certification-style OMF campaign: every failure type x lane x frequency x amplitude x waveform x
# tolerance draw x flight condition, plus healthy flights for the false-alarm rate.
# 3 conditions x (4 oscillating failures x 2 lanes x 12 frequencies x 4 amplitudes x 2 waveforms
# x 20 draws + spring rupture x 2 lanes x 20 draws + 1000 healthy) = 49,200 flights, each flown by
# every built-in monitor and the keep reference (6 today: 295,200 monitor-flights of 10 s, ~29
# CPU-hours at the ~0.35 s a monitor-flight measured here; tolerance_draws: 400 makes it ~1M flights).
# Meant for a cluster:
#   ray start --head  (then `ray start --address HEAD:6379` on every worker node)
#   python -m evaluate campaign campaigns/certification.yml --backend ray --address auto --out results/cert
# Interrupt it at will: rerunning the same command resumes from the shards on disk.
name: certification
description: all built-in monitors on the full OMF grid, 20 tolerance draws, three flight conditions
kind: grid
monitors: all
seed: 2024
shard_size: 40
format: parquet
flight:
  duration_s: 10.0
  tolerance_scale: 1.0
conditions:
  nominal: {}
  high_load:                    # heavy opposing hinge moment near the 50 % limit
    hm_gain_range_inlbf_per_deg: [400.0, 600.0]
    hm_offset_range_inlbf: [-4000.0, 4000.0]
  turbulence:                   # a gust in every flight, fast sweeps
    gust_probability: 1.0
    gust_amplitude_max_inlbf: 6000.0
    manoeuvre_weights: {hold: 1.0, step: 1.0, ramp: 1.0, doublet: 2.0, sine_sweep: 3.0}
grid:
  failures: [electrical_solid, electrical_liquid, lvdt_solid, lvdt_liquid, spring_rupture]
  lanes: [1, 2]
  frequencies_hz: [0.1, 0.3, 0.6, 1.0, 2.0, 3.0, 6.0, 10.0, 20.0, 30.0, 55.0, 80.0]
  amplitudes:
    electrical_solid: [8.0, 20.0, 50.0, 100.0]       # mA
    electrical_liquid: [0.5, 1.0, 4.0, 8.0]          # mA
    lvdt_solid: [0.005, 0.01, 0.05, 0.1]             # in
    lvdt_liquid: [0.002, 0.01, 0.02, 0.05]           # in
  waveforms: [sine, square]
  onsets_s: [2.0]
  phases_rad: [0.0]
  tolerance_draws: 20
  healthy_flights: 1000
summary:
  group_by: [[], [kind], [condition], [kind, lane], [kind, frequency_hz, amplitude]]
execution:
  backend: ray
  address: auto
