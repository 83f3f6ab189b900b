"""python -m train.lane_residual: the valve-model residual's lane ratios on keep-flights."""
import dataclasses
import json

import numpy as np
import pytest

from hydro_env.scenarios import Scenario
from train import detector as D
from train.lane_residual import lane_ratios, main, run, summary


def _omf(lane, kind, amplitude, seed):
    return Scenario.from_dict({"seed": seed, "duration_s": 3.0, "omf": {
        "kind": kind, "lane": lane, "onset_s": 1.0, "frequency_hz": 5.0, "amplitude": amplitude,
        "waveform": "sine", "phase_rad": 0.0}})


@pytest.fixture(scope="module")
def flights():
    sc = [_omf(1, "electrical_liquid", 2.0, 1), _omf(2, "electrical_liquid", 2.0, 2),
          _omf(2, "lvdt_liquid", 0.02, 3), Scenario.from_dict({"seed": 4, "duration_s": 3.0})]
    return D.fly_keep(sc, family="t")


def test_the_failed_lanes_residual_stands_out_and_the_ratio_follows_the_label(flights):
    """Clear current and LVDT failures on either lane: the failed lane's residual RMS is several times
    the healthy lane's; the healthy flight has no row; naming the other lane failed inverts the ratio."""
    rows = lane_ratios(flights, 0.5)
    assert [r["seed"] for r in rows] == [1, 2, 3]
    assert all(r["ratio"] > 2.0 and r["failed_rms_in_s"] > r["healthy_rms_in_s"] > 0 for r in rows), rows
    flipped = dataclasses.replace(flights, lane=np.where(flights.lane > 0, 3 - flights.lane, 0))
    np.testing.assert_allclose([r["ratio"] for r in lane_ratios(flipped, 0.5)], [1 / r["ratio"] for r in rows],
                               rtol=1e-6)
    s = summary(rows)
    assert s["omf_flights"] == 3 and s["below_1"] == 0 and s["min_ratio"] == min(r["ratio"] for r in rows)
    assert set(s["min_ratio_by_kind"]) == {"electrical_liquid", "lvdt_liquid"}
    assert summary([]) == {"omf_flights": 0}


def test_bad_input_is_refused_before_any_flight(tmp_path, capsys):
    with pytest.raises(ValueError, match=r"--window-s must be a number in \[0.01, 60\]"):
        run("dev", 0.0, str(tmp_path))
    with pytest.raises(ValueError, match="--suite: unknown suite 'nope'"):
        run("nope", 0.5, str(tmp_path))
    assert main(["--suite", "smoke", "--window-s", "100", "--data", str(tmp_path)]) == 2
    assert "--window-s" in capsys.readouterr().err and not list(tmp_path.iterdir())


def test_command_writes_every_flights_row(tmp_path):
    out = tmp_path / "r.json"
    assert main(["--suite", "smoke", "--data", str(tmp_path / "d"), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["suite"] == "smoke" and d["summary"]["omf_flights"] == len(d["flights"]) > 0
    assert all(r["family"] == "smoke" for r in d["flights"])
