"""Soak: flights at the edges of the scenario space, counts of NaN / divergence / exceptions, resumable."""
import json
import os

import numpy as np
import pytest

from evaluate.scaleout import soak as S


def test_flights_cover_the_edges():
    st = S.make_settings(70, seed=1, duration_s=1.0, shard_size=10)
    fl = [S.flight(st, i) for i in range(70)]
    assert [a for _, a, _, _ in fl[:7]] == S.actors() and set(S.actors()) >= {"random", "keep", "fusion"}
    scales = [s for _, _, s, _ in fl]
    assert 0.0 <= min(scales) and max(scales) <= S.MAX_TOLERANCE_SCALE and max(scales) > 3.0
    kinds = {sc.omf.kind for sc, *_ in fl if sc.omf is not None}
    assert kinds == {"electrical_solid", "electrical_liquid", "lvdt_solid", "lvdt_liquid", "spring_rupture"}
    elec = [sc.omf.amplitude for sc, *_ in fl if sc.omf is not None and sc.omf.kind.startswith("electrical")]
    assert max(elec) > 100.0  # beyond the default generator's 100 mA: towards the 1000 mA maximum
    assert fl[5][0] == S.flight(st, 5)[0]  # flight i from the settings and i alone
    with pytest.raises(ValueError, match=r"soak n_flights \(--n\) must be an integer in \[1, 10000000\], got 0"):
        S.make_settings(0)


def test_soak_counts_and_resumes(tmp_path, monkeypatch):
    st = S.make_settings(8, seed=2, duration_s=1.0, shard_size=3)
    out = str(tmp_path / "s")
    first = S.run_soak(out, st, jobs=1, max_shards=2)
    assert first["computed"] == 2 and first["missing"] == 1 and not first["complete"]
    stamp = os.stat(os.path.join(out, "shards", "soak-000000.json")).st_mtime_ns
    res = S.run_soak(out, st, jobs=1)
    assert res["complete"] and res["computed"] == 1
    assert os.stat(os.path.join(out, "shards", "soak-000000.json")).st_mtime_ns == stamp
    s = res["summary"]
    assert (s["flights"], s["nan"], s["diverged"], s["exception"]) == (8, 0, 0, 0)
    assert json.load(open(os.path.join(out, "summary.json")))["flights"] == 8
    with pytest.raises(ValueError, match="holds a soak with other settings"):
        S.run_soak(out, S.make_settings(9, seed=2, duration_s=1.0, shard_size=3), jobs=1)

    # a failing actor and a NaN observation are counted, not raised
    class Boom:
        name = "boom"

        def reset(self, seed=None):
            pass

        def act(self, obs):
            raise RuntimeError("monitor bug")

    monkeypatch.setattr("evaluate.scaleout.soak.make_monitor", lambda spec: Boom())
    rec = S.fly_one(st, 1)  # flight 1: the "keep" actor, here Boom
    assert rec["exception"] == "RuntimeError" and "monitor bug" in rec["detail"]
    from hydro_env.env import ElevatorOMFEnv
    env = ElevatorOMFEnv()
    real_reset = env.reset

    def nan_reset(**kw):
        obs, info = real_reset(**kw)
        return np.full_like(obs, np.nan), info
    env.reset = nan_reset
    rec = S.fly_one(st, 0, env)
    assert rec["nan"] and "non-finite observation at step 0" in rec["detail"]
    summ = S.summarise([rec, S.fly_one(st, 1)], st)
    assert (summ["nan"], summ["exception"], len(summ["failed"])) == (1, 1, 2)
