"""Budget of the environment at full force-fight: cycles of a 100 mA square electrical OMF until the exposure budget is spent (docs/environment.md). Run: PYTHONPATH=. python docs/budget_cycles.py"""
from hydro_env.env import ElevatorOMFEnv
from hydro_env.scenarios import Scenario
for f in (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 55.0):
    sc = Scenario.from_dict({"seed": 1, "duration_s": 30.0, "omf": {"kind": "electrical_solid", "lane": 1, "onset_s": 0.5,
        "frequency_hz": f, "amplitude": 100.0, "waveform": "square", "phase_rad": 0.0}})
    env = ElevatorOMFEnv(); env.reset(options={"scenario": sc})
    while True:
        _o, r, term, trunc, info = env.step(0)
        if term or trunc: break
    t = info["time_s"] - 0.5
    print(f"{f:5.1f} Hz: {'spent after %.2f s = %.1f cycles' % (t, t*f) if term else 'not spent in 30 s: budget used %.3f' % info['budget_used']}")
