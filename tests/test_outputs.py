"""Result files: paths checked before any compute, atomic writes, strict JSON, --force."""
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from evaluate import outputs as O

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_check_output_path(tmp_path):
    assert O.check_output_path(str(tmp_path / "r.json")) == str(tmp_path / "r.json")
    with pytest.raises(ValueError, match=r"--json '.*nope/r.json': the folder '.*nope' does not exist"):
        O.check_output_path(str(tmp_path / "nope" / "r.json"), what="--json")
    with pytest.raises(ValueError, match="is a folder; give a file path"):
        O.check_output_path(str(tmp_path))
    (tmp_path / "old.json").write_text("{}")
    with pytest.raises(ValueError, match=r"exists; pass --force \(force=True\) to overwrite it"):
        O.check_output_path(str(tmp_path / "old.json"))
    assert O.check_output_path(str(tmp_path / "old.json"), force=True)
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="is a file, not a folder"):
        O.check_output_dir(str(tmp_path / "file" / "figs"))
    assert O.check_output_dir(str(tmp_path / "new" / "figs"))


def test_strict_json_and_atomic_write(tmp_path):
    obj = {"a": math.nan, "b": [np.float64(np.inf), -math.inf, np.int64(3), (1.5, np.bool_(True))],
           "c": np.array([1.0, np.nan])}
    p = str(tmp_path / "x.json")
    O.atomic_write_json(p, obj)
    text = open(p).read()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [None, None, 3, [1.5, True]], "c": [1.0, None]}
    assert oct(os.stat(p).st_mode & 0o777) != oct(0o600)  # the mode open() gives, not mkstemp's
    with pytest.raises(TypeError):  # a failed write leaves the old file and no temporary
        O.atomic_write_json(p, {"x": object()})
    assert json.loads(open(p).read())["a"] is None and os.listdir(tmp_path) == ["x.json"]


@pytest.mark.parametrize("argv", [
    ["benchmark", "--suite", "smoke", "--monitors", "fusion", "--json", "/nonexistent/r.json"],
    ["benchmark", "--suite", "smoke", "--csv", "/nonexistent/r.csv"],
    ["validate", "--json", "/nonexistent/v.json"],
    ["bench", "--json", "/nonexistent/b.json"],
    ["damage-map", "--json", "/nonexistent/d.json"],
    ["calibrate", "--json", "/nonexistent/c.json"],
    ["observability", "--suite", "smoke", "--seeds", "1", "--json", "/nonexistent/o.json"],
])
def test_bad_output_path_fails_before_computing(argv):
    """Checked before the command's modules are imported: ~0.1 CPU-s (a benchmark takes minutes,
    importing numba alone ~0.5 s). CPU time, not wall time: the test holds on a loaded machine."""
    import resource

    def cpu():
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        return ru.ru_utime + ru.ru_stime
    c0 = cpu()
    r = subprocess.run([sys.executable, "-m", "evaluate", *argv], cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": ROOT}, timeout=60)
    assert r.returncode == 2 and "the folder '/nonexistent' does not exist" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert cpu() - c0 < 0.4


def test_benchmark_refuses_to_overwrite_and_writes_strict_json(tmp_path, capsys):
    from evaluate.__main__ import main
    old = tmp_path / "r.json"
    old.write_text("keep me")
    t0 = time.perf_counter()
    assert main(["benchmark", "--suite", "smoke", "--n", "1", "--monitors", "force_fight", "--json", str(old)]) == 2
    assert time.perf_counter() - t0 < 1.0 and old.read_text() == "keep me"
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["benchmark", "--suite", "smoke", "--n", "1", "--monitors", "force_fight", "--json", str(old),
                 "--csv", str(tmp_path / "r.csv"), "--force"]) == 0
    text = old.read_text()
    assert "NaN" not in text  # one healthy or undetected flight: latencies are NaN -> null
    res = json.loads(text)
    assert res["n_scenarios"] == 1 and res["results"][0]["latency_ms_median"] is None
    assert sorted(os.listdir(tmp_path)) == ["r.csv", "r.json"]
    for n in ("0", "-3"):
        assert main(["benchmark", "--suite", "smoke", "--n", n]) == 2
        assert r"n (--n, number of scenarios) must be an integer in [1, 1000000], got" in capsys.readouterr().err
    assert main(["benchmark", "--suite", "sweep", "--n", "3"]) == 2
    assert "the sweep suite is a fixed grid" in capsys.readouterr().err
