"""Is the model right: the thesis's published results recomputed (``validate``: the validation
rows of chapter 4, docs/validation.md), the step and frequency-response measurements they use
(``measurements``), the loop-speed calibration (``calibrate``), the ``Run_EF.m`` OMF sweeps and
fatigue checks (``omf_sweeps``), the damage map (``damage_map``) and the figures (``plots``)."""
