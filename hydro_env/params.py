"""Parameter sets as data (PyBaMM style): named values with units in the names, source cited.

* :func:`thesis_nominal`      ``Load_Parameters.m`` (Constantino 2010, Appendix) plus the model
  choices the thesis leaves open (marked ``# choice``, justified in docs/parameters.md).
* :func:`thesis_force_fight`  ``ff_gen.m`` applied to the nominal set (typos read as
  docs/references.md#tolerance-set says).
* :func:`calibrated`          the loop-speed reading fitted on the nominal STEP_ and FR_ rows only
  (docs/validation.md).

Per-lane values are 2-tuples (actuator 1, actuator 2). :class:`PlantParameters` validates a set on
construction (ValueError naming the parameter and the allowed range) and flattens it for the kernel.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .checks import choice, known_keys, number
from .plant import layout as L
from .plant.surface import KINEMATICS_TABLE_POINTS, kinematics_table, refit_kinematics
from .plant.valves import inverse_ramp_width
from .plant.ehsv import pilot_stage_damping, pilot_stage_frequency_rad_s, torque_motor_gain_inlb_per_ma

LANE_KEYS = (
    "supply_pressure_psi", "supply_loss_gain_psi_s_per_in3", "lvdt_gain", "lvdt_null_bias_in", "servo_amp_gain",
    "neutral_length_in", "hinge_distance_in", "horn_radius_in", "feedback_spring_lbf_per_in", "piston_area_in2",
    "chamber1_neutral_volume_in3", "chamber2_neutral_volume_in3", "friction_lbf", "actuator_stiffness_lbf_per_in",
    "piston_mass_lbf_s2_per_in", "piston_damping_lbf_s_per_in", "backlash_rad", "lug_stiffness_inlbf_per_rad",
)
CHOICES = {"pid_form": ("per_sample", "simulink"), "integrator": L.INTEGRATORS,
           "backlash_reading": ("half_width", "total_width")}


def neutral_chamber_volumes_in3(area_in2: float, stroke_max_in: float, stroke_min_in: float) -> tuple[float, float]:
    """(V01, V02) of one actuator at neutral. V011 = 1.2*Ap*|Xpmax|, V021 = 1.2*Ap*|Xpmin| as
    printed (Load_Parameters.m) make chamber 2 vanish at xp = 1.8 in (< Xpmax): choice, each chamber
    holds 1.2x the stroke it gives up (docs/parameters.md)."""
    return 1.2 * area_in2 * abs(stroke_min_in), 1.2 * area_in2 * abs(stroke_max_in)


def with_neutral_chamber_volumes(q: dict[str, Any]) -> dict[str, Any]:
    """``q`` with both actuators' chamber volumes recomputed from their piston areas (ff_gen.m and a
    scenario's tolerances change the areas; the volumes follow). Changes ``q`` and returns it."""
    (v11, v21), (v12, v22) = (neutral_chamber_volumes_in3(a, q["stroke_max_in"], q["stroke_min_in"])
                              for a in q["piston_area_in2"])
    q["chamber1_neutral_volume_in3"] = (v11, v12)
    q["chamber2_neutral_volume_in3"] = (v21, v22)
    return q


def thesis_nominal() -> dict[str, Any]:
    """Load_Parameters.m (thesis Appendix), in the thesis's in-lbf-s-psi system, used as they stand."""
    deg = math.pi / 180.0
    ap, xp_max, xp_min = 2.0, 2.0, -1.5  # Ap, Xpmax, Xpmin
    v01, v02 = neutral_chamber_volumes_in3(ap, xp_max, xp_min)
    return {
        # numerics (choice: docs/validation.md "Numerics")
        "substep_s": 1e-5,
        "integrator": "symplectic_euler",
        # hydraulic system (3.1)
        "supply_pressure_psi": (3000.0, 3000.0),  # Ps0 and the 2900 psid stall quote (4.1.1)
        "supply_loss_gain_psi_s_per_in3": (75.0, 75.0),  # K_Supply1/2
        "fluid_inertia_time_constant_s": 0.005,  # choice: line inertance / K_Supply
        "system_return_pressure_psi": 0.0,  # choice: reservoir behind the 100 psi return check valve
        # LVDT, Hardware_in (3.2.1.1-2)
        "lvdt_gain": (1.0, 1.0),  # Tol_LVDT1/2
        "lvdt_null_bias_in": (0.0, 0.0),  # NB_LVDT1/2
        "lvdt_corner_hz": 100.0,
        "frame_period_s": 1.0 / 500.0,  # T_ES
        # position loop (3.2.1.3)
        "rate_limit_deg_s": 40.0,
        "command_max_deg": 15.0,
        "command_min_deg": -25.0,
        "pid_kp_ma_per_in": 30.0,
        "pid_ki": 0.5,
        "pid_kd": 0.4,
        "pid_integral_limit_ma": 0.5,  # Limit_Int
        "current_limit_ma": 8.0,  # Imax
        "pid_form": "simulink",  # literal reading of a Simulink discrete PID block
        "pid_output_gain": 1.0,
        "nominal_neutral_length_in": 12.0,  # L0
        "nominal_hinge_distance_in": 13.0,  # C
        "nominal_horn_radius_in": 4.0,  # R
        # kinematics of each actuator (3.2.3, Real Kinematics)
        "neutral_length_in": (12.0, 12.0),
        "hinge_distance_in": (13.0, 13.0),
        "horn_radius_in": (4.0, 4.0),
        # Hardware_out (3.2.1.4)
        "servo_amp_gain": (1.0, 1.0),  # Tol_SA1/2
        "servo_amp_corner_hz": 100.0,
        # check valves (3.2.2.1.1-2)
        "check_valve_area_in2": 0.003,  # Acv
        "inlet_cracking_pressure_psi": 5.0,  # Pcvi
        "inlet_line_volume_in3": 1.0,  # Vcv
        "return_cracking_pressure_psi": 100.0,  # Pcvr
        "return_line_volume_in3": 1.0,  # choice: same as the inlet line (not given)
        "check_valve_cd_max": 0.67,
        "check_valve_full_open_ratio": 2.0,  # Cd reaches its max at 2x cracking (3.2.2.1.1)
        "initial_inlet_line_pressure_psi": 3000.0,  # Ps0
        "initial_return_line_pressure_psi": 200.0,  # Pt0
        # EHSV first stage (3.2.2.1.3)
        "armature_radius_in": 0.15,  # a
        "air_gap_in": 0.001,  # g
        "coil_turns": 1e4,  # Nc
        "magnet_flux_maxwell": 300.0,  # fig
        "armature_inertia_inlb_s2": 1e-3,  # Ja
        "feedback_spring_lbf_per_in": (4.7e4, 4.7e4),  # Kf1/2
        "flapper_arm_in": 0.5,  # r
        "spool_arm_in": 0.2,  # b
        "flapper_flow_gain_in3_s_per_in": 5.0,  # Kqp
        "spool_diameter_in": 0.2,
        "spool_end_length_in": 0.1,  # Vp = Av*0.1
        "spool_mass": 0.25,  # Mv, used as is (docs/references.md#units)
        "pilot_flow_pressure_coefficient": 4e-6,  # Kcp
        "bulk_modulus_psi": 1e5,  # Be
        # EHSV second stage (3.2.2.1.4)
        "slot_length_in": 0.25,  # Xlenght
        "slot_width_in": 0.15,  # Xwidth
        "spool_overlap_in": 5e-4,  # Xov
        "leak_areas_in2": (math.pi * 0.001 ** 2 / 4,) * 4 + (math.pi * 0.01 ** 2 / 4,),  # Aleak1..5
        "orifice_cd": 0.67,
        "fluid_temperature_f": 80.0,  # Temp, density from SAE AIR1362 as in the script
        "orifice_transition_pressure_psi": 1.0,  # choice: orifice regularisation (orifice.py)
        # cylinder (3.2.2.2)
        "piston_area_in2": (ap, ap),
        "external_leak_area_in2": math.pi * 0.001 ** 2,  # Aleakext
        "internal_leak_area_in2": math.pi * 0.005 ** 2,  # Aleakint
        "anticavitation_cracking_pressure_psi": 5.0,  # Pcvac
        "stroke_max_in": xp_max,  # Xpmax
        "stroke_min_in": xp_min,  # Xpmin
        "chamber1_neutral_volume_in3": (v01, v01),  # V011/V012, read as neutral_chamber_volumes_in3 says
        "chamber2_neutral_volume_in3": (v02, v02),  # V021/V022
        "friction_lbf": (150.0, 150.0),  # Ffric1/2
        "friction_velocity_band_in_s": 0.005,  # choice: smoothed Coulomb law (cylinder.py)
        "actuator_stiffness_lbf_per_in": (2e5, 2e5),  # Ka1/2, in series with the lug (choice)
        "end_stop_stiffness_lbf_per_in": 1e9,  # Kst
        "end_stop_damping_lbf_s_per_in": 2.7e4,  # choice: zeta ~0.3 on Kst with Mp
        "piston_mass_lbf_s2_per_in": (2.0, 2.0),  # Mp1/2, as is
        "piston_damping_lbf_s_per_in": (1.0, 1.0),  # Bp1/2
        "initial_chamber_pressure_psi": 1600.0,  # P10 = P20
        "cavitation_floor_psi": -14.0,  # choice: ~0 psia
        # surface (3.2.3)
        "backlash_rad": (0.06 * deg, 0.06 * deg),  # Backlash1/2 ("+-0.06 deg")
        "backlash_reading": "total_width",  # choice: Simulink Backlash block semantics (docs/parameters.md)
        "lug_stiffness_inlbf_per_rad": (1.5e6, 1.5e6),  # Kl1/2
        "surface_stiffness_inlbf_per_rad": 1.5e6,  # Kstr
        "surface_damping_inlbf_s_per_rad": 3e3,  # Bstr
        "surface_inertia_inlbf_s2_per_rad": 8.0,  # I
        # not in the thesis model (docs/failures.md)
        "mode_select_switch_time_s": 0.03,  # choice: solenoid mode-select valve, tens of ms
        "damping_orifice_area_in2": 0.004,  # choice: damped-mode orifice (docs/failures.md)
        "flapper_stop_in": 0.05,  # choice: xf = r*theta travel, ~2x the linear first stage's swing at a full current reversal
        "spool_stop_in": 0.25,  # choice: spool travel = slot length (Xlenght)
        "fatigue_sample_period_s": 1e-4,  # choice: loads sampled at 10 kHz for the rainflow counters
    }


# ff_gen.m (thesis Appendix): the parameters it perturbs and by how much. ("rel", d): x (1 +- d);
# ("abs", d): x +- d. D_C and D_R are absolute 0.1 in, D_L0 too; the rest relative. The scenario
# generator draws each actuator's value within the same bands (hydro_env.scenarios).
TOLERANCE_DELTAS = {
    "supply_loss_gain_psi_s_per_in3": ("rel", 0.10),  # D_Supply
    "lvdt_gain": ("rel", 0.01),  # D_LVDT: Tol_LVDT = 1*(1 +- 0.01)
    "neutral_length_in": ("abs", 0.1),  # D_L0
    "hinge_distance_in": ("abs", 0.1),  # D_C
    "horn_radius_in": ("abs", 0.1),  # D_R
    "servo_amp_gain": ("rel", 0.025),  # D_SA
    "piston_area_in2": ("rel", 0.01),  # D_Ap (chamber volumes follow)
    "friction_lbf": ("rel", 0.10),  # D_fric
    "actuator_stiffness_lbf_per_in": ("rel", 0.05),  # D_Ka
    "piston_mass_lbf_s2_per_in": ("rel", 0.01),  # D_Mp
    "piston_damping_lbf_s_per_in": ("rel", 0.01),  # D_Bp
    "backlash_rad": ("rel", 0.05),  # D_Blsh
    "lug_stiffness_inlbf_per_rad": ("rel", 0.05),  # D_Kl
}
# ff_gen.m adds each delta to actuator 1 and subtracts it from actuator 2, except D_C and D_R: added
# on both, as printed
FF_GEN_SAME_SIGN = ("hinge_distance_in", "horn_radius_in")


def apply_force_fight_tolerances(p: Mapping[str, Any]) -> dict[str, Any]:
    """ff_gen.m: +-tolerances in opposite directions on the two lanes (thesis Appendix, 4.1.1).

    Read as docs/references.md#tolerance-set says: D_K1 -> D_Kl, LO2/D_LO -> L02/D_L0, Theta02's
    stray parenthesis fixed, chamber volumes recomputed from the new areas. The computer keeps the
    nominal kinematics.
    """
    q = dict(p)
    for key, (how, delta) in TOLERANCE_DELTAS.items():
        signs = (1.0, 1.0 if key in FF_GEN_SAME_SIGN else -1.0)
        q[key] = tuple(x * (1 + s * delta) if how == "rel" else x + s * delta for x, s in zip(q[key], signs))
    return with_neutral_chamber_volumes(q)


def thesis_force_fight() -> dict[str, Any]:
    """Load_Parameters.m then ff_gen.m: the tolerance (force-fight) set."""
    return apply_force_fight_tolerances(thesis_nominal())


# The one named calibration (docs/validation.md): a reading of the discrete PID (Ki, Kd applied per
# sample, as a PID built from unit delays) and a gain on the PID output, fitted on the nominal
# STEP_P15_*, STEP_M25_* and FR_* rows only. Every other row is a prediction.
CALIBRATION = {"pid_form": "per_sample", "pid_output_gain": 1.43}  # python -m evaluate calibrate


def calibrated(base: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``base`` (default thesis_nominal) with the loop-speed calibration applied."""
    q = dict(thesis_nominal() if base is None else base)
    q.update(CALIBRATION)
    return q


PARAMETER_SETS = {
    "thesis_nominal": thesis_nominal,
    "thesis_force_fight": thesis_force_fight,
    "calibrated_nominal": lambda: calibrated(thesis_nominal()),
    "calibrated_force_fight": lambda: calibrated(thesis_force_fight()),
}


def parameter_set(name: str) -> dict[str, Any]:
    if name not in PARAMETER_SETS:
        raise ValueError(f"unknown parameter set {name!r}; allowed: {sorted(PARAMETER_SETS)}")
    return PARAMETER_SETS[name]()


def _rho_lbf_s2_in4(temp_f: float) -> float:
    """Load_Parameters.m: density from SAE AIR1362 (N.s2/m4 read as the script does), to lbf.s2/in4."""
    rho = (1.08 - 0.95) / (-70 - 90) * (temp_f - 90) + 0.95
    return 0.00009357268 * rho



_POSITIVE = (
    "substep_s", "supply_pressure_psi", "fluid_inertia_time_constant_s", "lvdt_corner_hz", "frame_period_s",
    "rate_limit_deg_s", "pid_integral_limit_ma", "current_limit_ma", "pid_output_gain",
    "nominal_neutral_length_in", "nominal_hinge_distance_in", "nominal_horn_radius_in", "neutral_length_in",
    "hinge_distance_in", "horn_radius_in", "servo_amp_corner_hz", "check_valve_area_in2",
    "inlet_cracking_pressure_psi", "inlet_line_volume_in3", "return_cracking_pressure_psi",
    "return_line_volume_in3", "armature_radius_in", "air_gap_in", "coil_turns",
    "magnet_flux_maxwell", "armature_inertia_inlb_s2", "flapper_arm_in", "spool_arm_in",
    "spool_diameter_in", "spool_end_length_in", "spool_mass", "bulk_modulus_psi",
    "slot_length_in", "slot_width_in", "orifice_transition_pressure_psi", "piston_area_in2",
    "chamber1_neutral_volume_in3", "chamber2_neutral_volume_in3", "friction_velocity_band_in_s",
    "end_stop_stiffness_lbf_per_in", "piston_mass_lbf_s2_per_in", "lug_stiffness_inlbf_per_rad",
    "surface_stiffness_inlbf_per_rad", "surface_inertia_inlbf_s2_per_rad",
    "mode_select_switch_time_s", "damping_orifice_area_in2", "flapper_stop_in", "spool_stop_in",
    "fatigue_sample_period_s", "anticavitation_cracking_pressure_psi", "lvdt_gain", "servo_amp_gain",
    "stroke_max_in",
)
_NONNEGATIVE = (
    "supply_loss_gain_psi_s_per_in3", "pid_kp_ma_per_in", "pid_ki", "pid_kd", "feedback_spring_lbf_per_in",
    "flapper_flow_gain_in3_s_per_in", "pilot_flow_pressure_coefficient", "external_leak_area_in2",
    "internal_leak_area_in2", "friction_lbf", "actuator_stiffness_lbf_per_in", "end_stop_damping_lbf_s_per_in",
    "piston_damping_lbf_s_per_in", "backlash_rad", "surface_damping_inlbf_s_per_rad", "leak_areas_in2",
)
# key -> (low, high, low open, high open); a key not listed: any finite number
RANGES: dict[str, tuple[float, float, bool, bool]] = {
    **{k: (0.0, math.inf, True, False) for k in _POSITIVE},
    **{k: (0.0, math.inf, False, False) for k in _NONNEGATIVE},
    "check_valve_cd_max": (0.0, 1.0, True, False), "orifice_cd": (0.0, 1.0, True, False),
    "check_valve_full_open_ratio": (1.0, math.inf, True, False), "fluid_temperature_f": (-70.0, 275.0, False, False),
    "stroke_min_in": (-math.inf, 0.0, False, True),
    "command_max_deg": (-90.0, 90.0, False, False), "command_min_deg": (-90.0, 90.0, False, False),  # deg
    "spool_overlap_in": (-1.0, 1.0, False, False),  # and within a slot length (checked with slot_length_in)
}


class PlantParameters:
    """A validated parameter set and its flat arrays for the kernel.

    >>> p = PlantParameters(thesis_nominal())
    >>> p.lane.shape, p.glob.shape
    ((2, 20), (80,))
    """

    def __init__(self, values: Mapping[str, Any] | None = None, **overrides):
        v = dict(thesis_nominal() if values is None else values)
        ref = thesis_nominal()
        for k, val in overrides.items():
            v[k] = val
        known_keys("parameters", v, sorted(ref), required=ref, noun="parameter")
        self.values = v
        self._validate()
        self.lane, self.glob = self._flatten()

    # ------------------------------------------------------------------ validation
    def _num(self, key, lo=None, hi=None, lo_open=False, hi_open=False):
        """Every value of ``key`` (both actuators' for a per-actuator one) within the range."""
        val = self.values[key]
        lo = -math.inf if lo is None else lo
        hi = math.inf if hi is None else hi
        for i, x in enumerate(val if isinstance(val, tuple) else (val,)):
            who = f" (actuator {i + 1})" if isinstance(val, tuple) else ""
            number(f"parameter {key!r}{who}", x, lo, hi, lo_open, hi_open)

    def _check_types(self):
        """Every parameter's type, finiteness and range (:data:`RANGES`), before anything compares or
        computes with them: a choice among its allowed strings, a number, a pair of numbers per
        actuator, five leak areas; ValueError naming the parameter and the allowed range."""
        v = self.values
        for key, nominal in thesis_nominal().items():
            lo, hi, lo_open, hi_open = RANGES.get(key, (-math.inf, math.inf, False, False))
            val = v[key]
            if key in CHOICES:
                choice(f"parameter {key!r}", val, CHOICES[key])
                continue
            if isinstance(nominal, tuple):
                n = len(nominal)
                if isinstance(val, (str, bytes, Mapping)) or not isinstance(val, (tuple, list, np.ndarray)) \
                        or np.ndim(val) != 1 or len(val) != n:
                    what = ("is per actuator: give a pair (actuator 1, actuator 2)" if key in LANE_KEYS
                            else f"needs {n} values")
                    raise ValueError(f"parameter {key!r} {what}, got {val!r}")
                for i, x in enumerate(val):
                    number(f"parameter {key!r}" + (f" (actuator {i + 1})" if key in LANE_KEYS else f"[{i}]"), x,
                           lo, hi, lo_open, hi_open)
                v[key] = tuple(val.tolist() if isinstance(val, np.ndarray) else val)
            else:
                number(f"parameter {key!r}", val, lo, hi, lo_open, hi_open)

    def _validate(self):
        v = self.values
        self._check_types()
        # Xov: overlap (> 0) or underlap (< 0) of the spool lands, within a slot length
        self._num("spool_overlap_in", lo=-v["slot_length_in"], hi=v["slot_length_in"])
        if not v["command_min_deg"] < v["command_max_deg"]:
            raise ValueError(f"parameters 'command_min_deg' ({v['command_min_deg']}) must be below "
                             f"'command_max_deg' ({v['command_max_deg']})")
        if not v["system_return_pressure_psi"] < min(v["supply_pressure_psi"]):
            raise ValueError("parameter 'system_return_pressure_psi' must be below 'supply_pressure_psi'")
        if v["pid_integral_limit_ma"] > v["current_limit_ma"]:
            raise ValueError("parameter 'pid_integral_limit_ma' must not exceed 'current_limit_ma'")
        ratio = v["frame_period_s"] / v["substep_s"]
        if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
            raise ValueError(f"parameter 'substep_s' ({v['substep_s']}) must divide 'frame_period_s' "
                             f"({v['frame_period_s']}) into a whole number of sub-steps")
        # chamber volumes stay positive over the whole stroke
        for lane in range(2):
            a = v["piston_area_in2"][lane]
            if v["chamber1_neutral_volume_in3"][lane] + a * v["stroke_min_in"] <= 0.0:
                raise ValueError(f"parameter 'chamber1_neutral_volume_in3' (actuator {lane + 1}) is too small: "
                                 "chamber 1 would vanish at stroke_min_in")
            if v["chamber2_neutral_volume_in3"][lane] - a * v["stroke_max_in"] <= 0.0:
                raise ValueError(f"parameter 'chamber2_neutral_volume_in3' (actuator {lane + 1}) is too small: "
                                 "chamber 2 would vanish at stroke_max_in")
        # kinematic triangles must close over the stroke (eq 3.8, 3.37-3.38)
        geoms = [("nominal", v["nominal_neutral_length_in"], v["nominal_hinge_distance_in"], v["nominal_horn_radius_in"])]
        geoms += [(f"actuator {i + 1}", v["neutral_length_in"][i], v["hinge_distance_in"][i], v["horn_radius_in"][i])
                  for i in range(2)]
        for who, l0, c, r in geoms:
            lo, hi = abs(c - r), c + r
            for length in (l0 + v["stroke_min_in"], l0 + v["stroke_max_in"]):
                if not lo < length < hi:
                    raise ValueError(f"kinematics of {who}: actuator length {length:.3f} in over the stroke must lie "
                                     f"in ({lo:.3f}, {hi:.3f}) in (|C-R|, C+R) for the law of cosines (eq 3.8)")

    # ------------------------------------------------------------------ flattening
    def _flatten(self):
        v = self.values
        lane = np.zeros((2, L.N_LANE_PARAM))
        half = 1.0 if v["backlash_reading"] == "half_width" else 0.5
        for i in range(2):
            l0, c, r = v["neutral_length_in"][i], v["hinge_distance_in"][i], v["horn_radius_in"][i]
            lane[i, L.LP_SUPPLY_PRESSURE] = v["supply_pressure_psi"][i]
            lane[i, L.LP_SUPPLY_LOSS_GAIN] = v["supply_loss_gain_psi_s_per_in3"][i]
            lane[i, L.LP_LVDT_GAIN] = v["lvdt_gain"][i]
            lane[i, L.LP_LVDT_BIAS] = v["lvdt_null_bias_in"][i]
            lane[i, L.LP_SERVO_AMP_GAIN] = v["servo_amp_gain"][i]
            lane[i, L.LP_NEUTRAL_LENGTH] = l0
            lane[i, L.LP_HINGE_DISTANCE] = c
            lane[i, L.LP_HORN_RADIUS] = r
            lane[i, L.LP_NEUTRAL_ANGLE] = math.acos((c * c + r * r - l0 * l0) / (2 * c * r))  # Theta0i
            lane[i, L.LP_FEEDBACK_SPRING] = v["feedback_spring_lbf_per_in"][i]
            lane[i, L.LP_PISTON_AREA] = v["piston_area_in2"][i]
            lane[i, L.LP_V01] = v["chamber1_neutral_volume_in3"][i]
            lane[i, L.LP_V02] = v["chamber2_neutral_volume_in3"][i]
            lane[i, L.LP_FRICTION] = v["friction_lbf"][i]
            lane[i, L.LP_ACTUATOR_STIFFNESS] = v["actuator_stiffness_lbf_per_in"][i]
            lane[i, L.LP_PISTON_MASS] = v["piston_mass_lbf_s2_per_in"][i]
            lane[i, L.LP_PISTON_DAMPING] = v["piston_damping_lbf_s_per_in"][i]
            lane[i, L.LP_BACKLASH_HALF] = v["backlash_rad"][i] * half
            lane[i, L.LP_LUG_STIFFNESS] = v["lug_stiffness_inlbf_per_rad"][i]
            lane[i, L.LP_INV_PISTON_MASS] = 1.0 / v["piston_mass_lbf_s2_per_in"][i]
        g = np.zeros(L.N_GLOBAL_PARAM)
        g[L.GP_DT] = v["substep_s"]
        g[L.GP_SUBSTEPS] = float(round(v["frame_period_s"] / v["substep_s"]))
        g[L.GP_FRAME_PERIOD] = v["frame_period_s"]
        g[L.GP_FLUID_TAU] = v["fluid_inertia_time_constant_s"]
        g[L.GP_SYSTEM_RETURN_P] = v["system_return_pressure_psi"]
        g[L.GP_LVDT_WC] = 2 * math.pi * v["lvdt_corner_hz"]
        g[L.GP_RATE_LIMIT] = v["rate_limit_deg_s"]
        g[L.GP_CMD_MAX] = v["command_max_deg"]
        g[L.GP_CMD_MIN] = v["command_min_deg"]
        g[L.GP_KP] = v["pid_kp_ma_per_in"]
        g[L.GP_KI] = v["pid_ki"]
        g[L.GP_KD] = v["pid_kd"]
        g[L.GP_INT_LIMIT] = v["pid_integral_limit_ma"]
        g[L.GP_CURRENT_LIMIT] = v["current_limit_ma"]
        g[L.GP_PID_FORM] = 0.0 if v["pid_form"] == "per_sample" else 1.0
        g[L.GP_PID_OUTPUT_GAIN] = v["pid_output_gain"]
        g[L.GP_SA_WC] = 2 * math.pi * v["servo_amp_corner_hz"]
        l0, c, r = v["nominal_neutral_length_in"], v["nominal_hinge_distance_in"], v["nominal_horn_radius_in"]
        g[L.GP_L0_NOM], g[L.GP_C_NOM], g[L.GP_R_NOM] = l0, c, r
        g[L.GP_THETA0_NOM] = math.acos((c * c + r * r - l0 * l0) / (2 * c * r))
        g[L.GP_CV_AREA] = v["check_valve_area_in2"]
        g[L.GP_INLET_CRACK] = v["inlet_cracking_pressure_psi"]
        g[L.GP_INLET_VOLUME] = v["inlet_line_volume_in3"]
        g[L.GP_RETURN_CRACK] = v["return_cracking_pressure_psi"]
        g[L.GP_RETURN_VOLUME] = v["return_line_volume_in3"]
        g[L.GP_CV_CD_MAX] = v["check_valve_cd_max"]
        g[L.GP_CV_FULL_OPEN_RATIO] = v["check_valve_full_open_ratio"]
        g[L.GP_KT] = torque_motor_gain_inlb_per_ma(v["armature_radius_in"], v["air_gap_in"], v["coil_turns"],
                                                   v["magnet_flux_maxwell"])
        g[L.GP_JA] = v["armature_inertia_inlb_s2"]
        g[L.GP_FLAPPER_R] = v["flapper_arm_in"]
        g[L.GP_SPOOL_B] = v["spool_arm_in"]
        av = math.pi * v["spool_diameter_in"] ** 2 / 4
        g[L.GP_KQP_AV] = v["flapper_flow_gain_in3_s_per_in"] / av
        whp = pilot_stage_frequency_rad_s(v["bulk_modulus_psi"], av, av * v["spool_end_length_in"], v["spool_mass"])
        g[L.GP_WHP] = whp
        g[L.GP_ZHP] = pilot_stage_damping(whp, v["pilot_flow_pressure_coefficient"], v["spool_mass"], av)
        g[L.GP_SLOT_LENGTH] = v["slot_length_in"]
        g[L.GP_SLOT_WIDTH] = v["slot_width_in"]
        g[L.GP_OVERLAP] = v["spool_overlap_in"]
        g[L.GP_ALEAK1:L.GP_ALEAK5 + 1] = v["leak_areas_in2"]
        g[L.GP_CD] = v["orifice_cd"]
        g[L.GP_SQRT_2_RHO] = math.sqrt(2.0 / _rho_lbf_s2_in4(v["fluid_temperature_f"]))
        g[L.GP_P_TRANSITION] = v["orifice_transition_pressure_psi"]
        g[L.GP_AEXT] = v["external_leak_area_in2"]
        g[L.GP_AINT] = v["internal_leak_area_in2"]
        g[L.GP_ANTICAV_CRACK] = v["anticavitation_cracking_pressure_psi"]
        g[L.GP_XP_MAX] = v["stroke_max_in"]
        g[L.GP_XP_MIN] = v["stroke_min_in"]
        g[L.GP_STOP_STIFFNESS] = v["end_stop_stiffness_lbf_per_in"]
        g[L.GP_STOP_DAMPING] = v["end_stop_damping_lbf_s_per_in"]
        g[L.GP_FRICTION_VELOCITY] = v["friction_velocity_band_in_s"]
        g[L.GP_BULK_MODULUS] = v["bulk_modulus_psi"]
        g[L.GP_SURF_STIFFNESS] = v["surface_stiffness_inlbf_per_rad"]
        g[L.GP_SURF_DAMPING] = v["surface_damping_inlbf_s_per_rad"]
        g[L.GP_SURF_INERTIA] = v["surface_inertia_inlbf_s2_per_rad"]
        g[L.GP_CAVITATION_P] = v["cavitation_floor_psi"]
        g[L.GP_INTEGRATOR] = float(L.INTEGRATORS.index(v["integrator"]))
        # kinematics tables (eq 3.37-3.38) over the stroke plus a margin for the end-stop penetration
        x0, x1 = v["stroke_min_in"] - 0.25, v["stroke_max_in"] + 0.25
        n = KINEMATICS_TABLE_POINTS
        g[L.GP_KIN_X0] = x0
        g[L.GP_KIN_INV_H] = (n - 1) / (x1 - x0)
        self.kin = np.stack([kinematics_table(lane[i, L.LP_NEUTRAL_LENGTH], lane[i, L.LP_HINGE_DISTANCE],
                                              lane[i, L.LP_HORN_RADIUS], lane[i, L.LP_NEUTRAL_ANGLE],
                                              lane[i, L.LP_LUG_STIFFNESS], lane[i, L.LP_ACTUATOR_STIFFNESS], x0, x1, n)
                             for i in range(2)])
        g[L.GP_INV_JA] = 1.0 / g[L.GP_JA]
        g[L.GP_INV_P_TRANSITION] = 1.0 / g[L.GP_P_TRANSITION]
        g[L.GP_SQRT_P_TRANSITION] = math.sqrt(g[L.GP_P_TRANSITION])
        g[L.GP_INV_FRICTION_VELOCITY] = 1.0 / g[L.GP_FRICTION_VELOCITY]
        g[L.GP_INV_SURF_INERTIA] = 1.0 / g[L.GP_SURF_INERTIA]
        g[L.GP_INV_FLUID_TAU] = 1.0 / g[L.GP_FLUID_TAU]
        ratio = v["check_valve_full_open_ratio"]
        g[L.GP_INLET_INV_RAMP] = inverse_ramp_width(v["inlet_cracking_pressure_psi"], ratio)
        g[L.GP_RETURN_INV_RAMP] = inverse_ramp_width(v["return_cracking_pressure_psi"], ratio)
        g[L.GP_ANTICAV_INV_RAMP] = inverse_ramp_width(v["anticavitation_cracking_pressure_psi"], ratio)
        g[L.GP_BETA_OVER_V_INLET] = v["bulk_modulus_psi"] / v["inlet_line_volume_in3"]
        g[L.GP_BETA_OVER_V_RETURN] = v["bulk_modulus_psi"] / v["return_line_volume_in3"]
        # divergence detection: no pressure of this plant can physically leave this range
        g[L.GP_VALID_P_MIN] = v["cavitation_floor_psi"] - 500.0
        g[L.GP_VALID_P_MAX] = 10.0 * max(max(v["supply_pressure_psi"]), v["initial_inlet_line_pressure_psi"],
                                         v["initial_chamber_pressure_psi"])
        g[L.GP_MSV_SWITCH_TIME] = v["mode_select_switch_time_s"]
        g[L.GP_DAMPING_ORIFICE] = v["damping_orifice_area_in2"]
        g[L.GP_FLAPPER_STOP] = v["flapper_stop_in"] / v["flapper_arm_in"]
        g[L.GP_SPOOL_STOP] = v["spool_stop_in"]
        # rounded to whole sub-steps, at least one
        g[L.GP_FATIGUE_DECIMATION] = float(max(1, round(v["fatigue_sample_period_s"] / v["substep_s"])))
        return lane, g

    # ------------------------------------------------------------------ helpers
    def replace(self, **changes) -> "PlantParameters":
        return PlantParameters(self.values, **changes)

    def initial_state(self):
        """Initial continuous state and discrete memory (Load_Parameters.m initial values, all at rest)."""
        v = self.values
        x = np.zeros(L.N_STATE)
        d = np.zeros(L.N_DISC)
        for i in range(2):
            d[L.D_LANE0 + i * L.N_LANE_DISC + L.DL_PASSIVATED_AT] = -1.0
        for i in range(2):
            o = i * L.N_LANE_STATE
            x[o + L.S_SUPPLY_P] = v["supply_pressure_psi"][i]
            x[o + L.S_INLET_P] = v["initial_inlet_line_pressure_psi"]
            x[o + L.S_RETURN_P] = v["initial_return_line_pressure_psi"]
            x[o + L.S_P1] = v["initial_chamber_pressure_psi"]
            x[o + L.S_P2] = v["initial_chamber_pressure_psi"]
            refit_kinematics(d, self.lane, i, x[o + L.S_XP])  # this frame's real kinematics (surface.py)
        return x, d

    @property
    def whp_hz(self) -> float:
        return self.glob[L.GP_WHP] / (2 * math.pi)

    def __repr__(self):
        return f"PlantParameters({len(self.values)} values)"
