"""Evaluation (``python -m evaluate``), one sub-package per question it answers:

* ``evaluate.model``: is the model right? The validation rows of the thesis (``validate``), the
  step and frequency-response measurements (``measurements``), the loop-speed calibration, the
  OMF sweeps and fatigue checks (``omf_sweeps``), the damage map and the figures.
* ``evaluate.benchmark``: how good is a monitor? The fixed suites, flying monitors on them
  (``flights``), scoring their outcomes (``scoring``), threshold tuning, Minari datasets.
* ``evaluate.scaleout``: how does it scale? Campaigns, the local and Ray backends, Ray Tune over
  monitor thresholds, the soak.
* ``evaluate.speed``: how fast is the plant? Time per sub-step, real-time factor, JIT start-up.

``evaluate.outputs`` checks every result file before the work and writes it atomically.
"""
