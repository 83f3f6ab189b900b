"""evaluate.model.omf_observability: the ideal observer's d' of an OMF against its healthy twin
and (liquid kinds) against its mirror on the other lane."""
import dataclasses
import math

import pytest

from evaluate.model.omf_observability import channel_sigmas, main, mirror_omf, observability
from hydro_env.plant import layout as L
from hydro_env.scenarios import OMF, Scenario, SensorNoise


def _flight(kind="electrical_liquid", amplitude=0.5, frequency_hz=2.0, noise=None, duration_s=2.5):
    return Scenario(seed=7, duration_s=duration_s, omf=OMF(kind, 1, 0.5, frequency_hz, amplitude, "sine", 0.3),
                    noise=noise or SensorNoise())


def test_mirror_is_the_other_lane_with_the_opposite_sign():
    m = mirror_omf(OMF("lvdt_liquid", 1, 0.5, 2.0, 0.01, "sine", 0.3))
    assert (m.lane, m.kind, m.amplitude, m.frequency_hz) == (2, "lvdt_liquid", 0.01, 2.0)
    assert m.phase_rad == pytest.approx(0.3 + math.pi)
    assert mirror_omf(m).lane == 1 and mirror_omf(m).phase_rad == pytest.approx(0.3 + 2 * math.pi - 2 * math.pi)
    assert -2 * math.pi <= mirror_omf(OMF("lvdt_liquid", 1, 0.5, 2.0, 0.01, "sine", 6.0)).phase_rad <= 2 * math.pi
    with pytest.raises(ValueError, match="omf.kind: a mirror is defined for the liquid kinds"):
        mirror_omf(OMF("electrical_solid", 1, 0.5, 2.0, 10.0))


def test_noise_of_each_channel():
    s = channel_sigmas(SensorNoise(1e-4, 0.0, 2.0, 0.0, 5e-3))
    assert s[L.F_LVDT] == s[L.F_LVDT + 1] == pytest.approx(1e-4)
    assert s[L.F_DELTA_P] == pytest.approx(2.0 * math.sqrt(2.0))  # P1 - P2, each sensed
    assert s[L.F_CURRENT_CMD + 1] == pytest.approx(5e-3) and s[L.F_SURFACE_CMD] == 0.0
    assert channel_sigmas(SensorNoise(0.0, 12 ** 0.5, 0.0, 0.0, 0.0))[L.F_LVDT] == pytest.approx(1.0)  # q^2 / 12


def test_a_zero_omf_is_invisible_and_d_prime_scales_with_the_noise():
    zero = observability(_flight(amplitude=0.0))
    assert zero["d_prime_detect"] == 0.0 and zero["d_prime_lane"] == 0.0
    assert zero["miss_rate_ideal"] == pytest.approx(0.5) and zero["wrong_lane_rate_ideal"] == pytest.approx(0.5)
    quiet = SensorNoise(1e-4, 0.0, 1.5, 0.0, 5e-3)
    a = observability(_flight(noise=quiet))
    b = observability(_flight(noise=SensorNoise(2e-4, 0.0, 3.0, 0.0, 1e-2)))
    assert a["d_prime_detect"] > 10 and a["d_prime_lane"] > 10  # 0.5 mA at 2 Hz for 2 s: plainly there
    assert b["d_prime_detect"] == pytest.approx(a["d_prime_detect"] / 2, rel=1e-9)
    assert b["d_prime_lane"] == pytest.approx(a["d_prime_lane"] / 2, rel=1e-9)
    assert a["frames"] == b["frames"] > 0 and a["deadline_s"] == pytest.approx(2.5, abs=0.01)
    smaller = observability(_flight(amplitude=0.3, noise=quiet))
    assert 0 < smaller["d_prime_detect"] < a["d_prime_detect"]
    # 0.1 mA changes nothing any sensor sees in these 2.5 s of a still flight (the spool's overlap,
    # ehsv.py): the features are equal bit for bit and d' is exactly 0
    assert observability(_flight(amplitude=0.1, noise=quiet))["d_prime_detect"] == 0.0
    short = observability(_flight(noise=quiet), window_s=0.5)
    assert short["deadline_s"] == pytest.approx(1.0) and short["frames"] < a["frames"]
    assert short["d_prime_detect"] < a["d_prime_detect"]


def test_a_solid_omf_is_detected_against_its_twin_not_mirrored_and_the_deadline_is_its_spent_budget():
    solid = observability(_flight("electrical_solid", 20.0))
    assert solid["d_prime_lane"] is None and solid["wrong_lane_rate_ideal"] is None and solid["d_prime_detect"] > 0
    assert solid["budget_spent_at_s"] is not None and solid["deadline_s"] == solid["budget_spent_at_s"]
    assert solid["budget_used_at_deadline"] >= 1.0 > solid["healthy_twin_budget_used_at_deadline"]
    frame_s = 0.002
    assert solid["frames"] == pytest.approx((solid["deadline_s"] - 0.5) / frame_s, abs=1.0)


def test_the_mirror_is_the_opposite_signal_and_a_symmetric_rig_sees_it_alike():
    from hydro_env.plant.failures import WAVEFORMS, wave
    for name, code in WAVEFORMS.items():
        for phase in (-6.0, -1.0, 0.0, 0.3, 2.5, 6.2):
            o = OMF("lvdt_liquid", 1, 0.5, 2.0, 0.01, name, phase)
            m = mirror_omf(o)
            for t in (0.51, 0.6, 0.77, 1.3):
                assert wave(t, 0.5, 2.0, m.phase_rad, code) == pytest.approx(-wave(t, 0.5, 2.0, phase, code), abs=1e-9)
    # no tolerances, no load: the two lanes are alike, so lane 1 +s and its mirror lane 2 -s are equally
    # far from each other whichever is the flight
    sc = _flight("lvdt_liquid", 0.01, noise=SensorNoise(1e-4, 0.0, 1.5, 0.0, 5e-3))
    mir = dataclasses.replace(sc, omf=mirror_omf(sc.omf))
    a, b = observability(sc), observability(mir)
    assert a["d_prime_lane"] > 1 and b["d_prime_lane"] == pytest.approx(a["d_prime_lane"], rel=1e-6)


def test_bad_input_is_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match="scenario: a Scenario with an OMF"):
        observability(Scenario(seed=1, duration_s=1.0))
    with pytest.raises(ValueError, match="window_s"):
        observability(_flight(), window_s=-1.0)
    with pytest.raises(ValueError, match="--suite: unknown suite 'nope'"):
        main("nope", [1])
    with pytest.raises(ValueError, match="--seeds: 1 is not a flight of 'smoke'"):
        main("smoke", [1])
    out = tmp_path / "o.json"
    out.write_text("{}")
    with pytest.raises(ValueError, match="--json"):  # before anything flies
        main("smoke", [1], json_path=str(out))
    from evaluate.__main__ import main as cli
    assert cli(["observability", "--suite", "smoke", "--seeds", "1x"]) == 2


def test_the_command_writes_its_rows(tmp_path):
    from evaluate.benchmark.suites import suite_scenarios
    sc = next(s for s in suite_scenarios("smoke") if s.omf is not None and s.omf.kind in ("electrical_liquid", "lvdt_liquid"))
    healthy = next(s for s in suite_scenarios("smoke") if s.omf is None)
    with pytest.raises(ValueError, match=f"--seeds: flight {healthy.seed} of 'smoke' is healthy"):
        main("smoke", [healthy.seed])
    out = tmp_path / "o.json"
    assert main("smoke", [sc.seed], [sc.omf.frequency_hz * 2], window_s=1.0, json_path=str(out)) == 0
    import json
    rows = json.loads(out.read_text())["rows"]
    assert [r["as_flown"] for r in rows] == [True, False] and rows[1]["frequency_hz"] == pytest.approx(sc.omf.frequency_hz * 2)
    assert all(r["deadline_s"] <= r["onset_s"] + 1.0 + 1e-9 for r in rows)
    again = next(s for s in suite_scenarios("smoke") if s.seed == sc.seed)
    assert again.to_dict() == sc.to_dict()  # the suite's scenario is as it was
