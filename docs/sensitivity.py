"""Sensitivity of the force-fight step rows to the free choices (docs/validation.md). Run: python docs/sensitivity.py"""
import sys, json
from hydro_env import PlantParameters, calibrated, thesis_force_fight, thesis_nominal
from evaluate.model.validate import run_step, HALF_MAX_HINGE_MOMENT_INLBF as H
cases = [{}, {"friction_velocity_band_in_s":0.001}, {"friction_velocity_band_in_s":0.02}, {"fluid_inertia_time_constant_s":0.001}, {"fluid_inertia_time_constant_s":0.02},
         {"return_line_volume_in3":5.0}, {"orifice_transition_pressure_psi":5.0}, {"backlash_reading":"half_width"}, {"actuator_stiffness_lbf_per_in":(0.0,0.0)}]
for c in cases:
    f = calibrated(thesis_force_fight()); f.update(c)
    n = calibrated(thesis_nominal()); n.update({k:v for k,v in c.items()})
    if "actuator_stiffness_lbf_per_in" in c: pass
    e,_ = run_step(PlantParameters(f), 15.0)
    a,_ = run_step(PlantParameters(n), 15.0)
    d,_ = run_step(PlantParameters(n), 15.0, H)
    print(c, f"FF ts {e['ts_s']:.3f} tp {e['tp_s']:.3f} mp {e['mp_pct']:.2f} sse {e['sse_deg']:.3f} load {e['force_fight_lbf']:.0f} | P15 tr {a['tr_s']:.3f} td {a['td_s']:.3f} mp {a['mp_pct']:.2f} | AID mp {d['mp_pct']:.2f}")
