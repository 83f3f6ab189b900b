"""Campaigns: spec validation, index-addressable flights, shards, resume, summary = benchmark metrics,
and the same records on the local process pool and on a local Ray instance (ray.init(num_cpus=2))."""
import copy
import json
import os
import sys

import pytest

from evaluate.scaleout import backends as BK
from evaluate.benchmark import flights as FL
from evaluate.benchmark import scoring as SC
from evaluate.benchmark import suites as B
from evaluate.scaleout import campaign as C

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# 2 s flights: 2 failures x 2 frequencies + 1 spring rupture, 2 draws, + 2 healthy = 12 flights x 2 monitors
SPEC = {
    "name": "t", "kind": "grid", "monitors": ["force_fight"], "seed": 3, "shard_size": 3,
    "flight": {"duration_s": 2.0, "segment_duration_range_s": [0.3, 1.0]},
    "grid": {"failures": ["electrical_liquid", "lvdt_solid", "spring_rupture"], "lanes": [1],
             "frequencies_hz": [3.0, 30.0], "amplitudes": {"electrical_liquid": [4.0], "lvdt_solid": [0.05]},
             "onsets_s": [0.5], "tolerance_draws": 2, "healthy_flights": 2},
    "summary": {"group_by": [[], ["kind"], ["kind", "frequency_hz"]]},
}


def spec(**over):
    s = copy.deepcopy(SPEC)
    s.update(over)
    return s


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted local run (2 processes): records and result."""
    out = str(tmp_path_factory.mktemp("ref"))
    res = C.run_campaign(spec(), out, jobs=2)
    assert res["complete"] and res["computed"] == list(range(4))
    return C.load_results(out), res


# ---------------------------------------------------------------------------------------------- spec
@pytest.mark.parametrize("raw, match", [
    (spec(shards=3), "unknown key 'shards'; allowed keys"),
    (spec(kind="lattice"), r"campaign.kind = 'lattice' is not allowed; allowed: \['grid', 'monte_carlo', 'suite'\]"),
    (spec(format="xlsx"), "campaign.format = 'xlsx' is not allowed"),
    (spec(monitors=["no_such_monitor"]), "unknown monitor 'no_such_monitor'"),
    (spec(monitors=[{"name": "residual", "params": {"threshold": 1}}]), "bad params.*allowed params.*threshold_in"),
    (spec(monitors=["residual", {"name": "residual"}]), "label 'residual' is used twice"),
    (spec(execution={"backend": "spark"}), r"backend = 'spark' is not allowed; allowed: \['local', 'ray'\]"),
    (spec(flights=10), "campaign.flights applies to kind 'monte_carlo'"),
    (spec(conditions={"c": {"tolerance_scale": 9.0}}), r"conditions\['c'\].*tolerance_scale"),
    (spec(conditions={"c": {"wind": 1}}), r"conditions\['c'\]: unknown key 'wind'"),
    (spec(summary={"group_by": [["colour"]]}), r"summary.group_by\[0\]\[0\] = 'colour' is not allowed"),
    (spec(shard_size=0), "campaign.shard_size must be an integer"),
])
def test_bad_specs_name_the_parameter(raw, match):
    with pytest.raises(ValueError, match=match):
        C.load_spec(raw)


@pytest.mark.parametrize("grid_over, match", [
    ({"failures": ["electrical_solid", "short_circuit"]}, r"grid.failures\[1\] = 'short_circuit' is not allowed"),
    ({"lanes": [1, 3]}, r"grid.lanes\[1\] = 3 is not allowed; allowed: \[1, 2\]"),
    ({"frequencies_hz": [3.0, -1.0]}, r"grid.frequencies_hz\[1\] = -1.0 is outside the allowed range \(0.0, 250.0\]"),
    ({"frequencies_hz": ["fast"]}, r"grid.frequencies_hz\[0\] must be a finite number in \(0.0, 250.0\], got 'fast'"),
    ({"amplitudes": {"electrical_liquid": [4.0], "lvdt_solid": [5.0]}}, r"lvdt_solid.*outside the allowed range"),
    ({"amplitudes": {"electrical_liquid": [4.0]}}, "grid.amplitudes: missing 'lvdt_solid'"),
    ({"onsets_s": [3.0]}, r"grid.onsets_s\[0\] = 3.0 is outside the allowed range \[0.0, 2.0\]"),
    ({"tolerance_draws": 0}, "grid.tolerance_draws must be an integer"),
    ({"waveforms": ["sawtooth"]}, r"grid.waveforms\[0\] = 'sawtooth' is not allowed"),
    ({"speed": 1}, "campaign.grid: unknown key 'speed'"),
])
def test_bad_grid_values(grid_over, match):
    s = spec()
    s["grid"].update(grid_over)
    with pytest.raises(ValueError, match=match):
        C.load_spec(s)


def test_unknown_backend_everywhere(tmp_path):
    with pytest.raises(ValueError, match=r"backend = 'slurm' is not allowed; allowed: \['local', 'ray'\]"):
        C.run_campaign(spec(), str(tmp_path), backend="slurm")
    with pytest.raises(ValueError, match="backend = 'slurm'"):
        FL.fly_suite(B.suite_scenarios("smoke", 1), ["residual"], backend="slurm")
    with pytest.raises(ValueError, match="applies to backend 'ray' only"):
        BK.get_backend("local", address="auto")


def test_ray_missing_gives_the_install_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(BK.BackendUnavailable, match=r"pip install -e '\.\[ray\]'"):
        BK.get_backend("ray")


def test_layout_is_index_addressable():
    s = C.load_spec(spec())
    assert s["n_flights"] == (2 * 2 + 1) * 2 + 2  # (2 failures x 2 freqs + spring) x 2 draws + 2 healthy
    lay = C._Layout(s)
    alls = C.scenarios(s)
    assert [lay.scenario(i)[0] for i in (7, 2, 11)] == [alls[7], alls[2], alls[11]]  # any order, same flights
    assert C.scenarios(s) == alls
    kinds = [None if x.omf is None else x.omf.kind for x in alls]
    assert kinds.count(None) == 2 and kinds.count("spring_rupture") == 2
    # one tolerance draw = one base scenario for every grid point (common random numbers)
    d0 = [x for x in alls if x.omf is not None and x.omf.kind == "electrical_liquid"]
    assert d0[0].tolerances == d0[2].tolerances and d0[0].tolerances != d0[1].tolerances
    # another seed, other draws; the hash follows what decides results, not where it runs
    assert C.scenarios(spec(seed=4))[0].tolerances != alls[0].tolerances
    assert C.spec_hash(s) == C.spec_hash(C.load_spec(spec(execution={"backend": "ray", "jobs": 8})))
    assert C.spec_hash(s) != C.spec_hash(C.load_spec(spec(seed=4)))
    mc = C.load_spec({"kind": "monte_carlo", "flights": 5, "monitors": ["residual"],
                      "conditions": {"a": {}, "b": {"tolerance_scale": 2.0}}})
    assert mc["n_flights"] == 10 and len({x.seed for x in C.scenarios(mc)}) == 10


def test_shard_files_round_trip(tmp_path, reference):
    recs = reference[0][:6]
    assert any(r["detection_time_s"] is None for r in recs) and any(r["kind"] is None for r in reference[0])
    p = str(tmp_path / "x.csv")
    C.write_records(p, recs, "csv")
    assert C.read_records(p) == recs
    pytest.importorskip("pyarrow")
    p = str(tmp_path / "x.parquet")
    C.write_records(p, reference[0], "parquet")
    assert C.read_records(p) == reference[0]


# ---------------------------------------------------------------------------------------------- local runs
def test_summary_is_the_benchmark_metrics(reference):
    recs, res = reference
    assert len(recs) == 12 * 2 and [r["monitor"] for r in recs[:2]] == ["keep", "force_fight"]
    assert [r["flight"] for r in recs[::2]] == list(range(12))
    for m in ("keep", "force_fight"):
        want = SC.leaderboard_row([r for r in recs if r["monitor"] == m])
        got = next(r for r in res["rows"] if r["monitor"] == m and r["group_by"] == "all")
        for k, v in want.items():
            assert got[k] == pytest.approx(v, rel=1e-12, nan_ok=True), k
    by_kind = [r for r in res["rows"] if r["group_by"] == "kind" and r["monitor"] == "keep"]
    assert sorted(r["group"] for r in by_kind) == ["electrical_liquid", "healthy", "lvdt_solid", "spring_rupture"]
    assert sum(r["n_flights"] for r in by_kind) == 12
    summary = json.load(open(os.path.join(res["out_dir"], "summary.json")))
    assert summary["n_flights"] == 12 and summary["spec_hash"] == res["spec_hash"]
    assert os.path.exists(os.path.join(res["out_dir"], "summary.csv"))


def test_partial_campaign_resumes_without_recomputing(tmp_path, reference):
    out = str(tmp_path / "c")
    first = C.run_campaign(spec(), out, jobs=1, max_shards=2)  # stopped on purpose after two shards
    assert first["computed"] == [0, 1] and not first["complete"] and not first["rows"]
    assert not os.path.exists(os.path.join(out, "summary.json"))
    shard = [os.path.join(out, "shards", f"shard-{k:06d}.csv") for k in (0, 1)]
    stamps = [os.stat(p).st_mtime_ns for p in shard]
    second = C.run_campaign(spec(), out, jobs=2)
    assert second["skipped"] == [0, 1] and second["computed"] == [2, 3] and second["complete"]
    assert [os.stat(p).st_mtime_ns for p in shard] == stamps  # finished shards untouched
    assert C.load_results(out) == reference[0]  # = the uninterrupted run
    third = C.run_campaign(spec(), out)
    assert third["computed"] == [] and third["skipped"] == [0, 1, 2, 3]
    # a lost shard: only that shard is flown again
    os.remove(os.path.join(out, "shards", "shard-000002.csv"))
    fourth = C.run_campaign(spec(), out, jobs=1)
    assert fourth["computed"] == [2] and C.load_results(out) == reference[0]
    assert sorted(os.listdir(os.path.join(out, "shards"))) == [f"shard-{k:06d}.csv" for k in range(4)]
    # a changed spec is refused, then rebuilt on request
    with pytest.raises(ValueError, match=r"hashes to .*rebuild=True \(--rebuild\)"):
        C.run_campaign(spec(seed=4), out, max_shards=0)
    rebuilt = C.run_campaign(spec(seed=4), out, max_shards=0, rebuild=True)
    assert rebuilt["computed"] == [] and os.listdir(os.path.join(out, "shards")) == []
    assert C.read_manifest(out)["spec_hash"] == C.spec_hash(C.load_spec(spec(seed=4)))


def test_a_campaign_begun_with_earlier_columns_resumes_with_them(tmp_path, reference):
    """A campaign whose manifest predates the ``damaging_by_omf`` column: its shards keep the columns
    it began with (written and read so), its records say None there, and the rest equals a new run."""
    out = str(tmp_path / "old")
    first = C.run_campaign(spec(), out, jobs=1, max_shards=1)
    assert first["computed"] == [0]
    man_path = os.path.join(out, "manifest.json")
    man = json.load(open(man_path))
    old_cols = [c for c in man["columns"] if c != "damaging_by_omf"]
    assert len(old_cols) == len(man["columns"]) - 1
    man["columns"] = old_cols
    json.dump(man, open(man_path, "w"))
    C.write_records(os.path.join(out, "shards", "shard-000000.csv"), reference[0][:6], "csv", tuple(old_cols))
    assert C.run_campaign(spec(), out, jobs=1)["complete"]
    for k in range(4):
        with open(os.path.join(out, "shards", f"shard-{k:06d}.csv")) as fh:
            assert fh.readline().strip().split(",") == old_cols
    got = C.load_results(out)
    assert any(r["damaging_by_omf"] is not None for r in reference[0])  # the new run labels its damaging OMFs
    assert all(r["damaging_by_omf"] is None for r in got)
    assert got == [{**r, "damaging_by_omf": None} for r in reference[0]]
    man["columns"] = old_cols[:-1]  # a column set no version wrote
    json.dump(man, open(man_path, "w"))
    with pytest.raises(C.ShardError, match="not this version's.*--rebuild"):
        C.load_results(out)
    rebuilt = C.run_campaign(spec(), out, jobs=1, rebuild=True)  # --rebuild: flown again with today's columns
    assert rebuilt["computed"] == [0, 1, 2, 3] and C.read_manifest(out)["columns"] == list(C.COLUMN_NAMES)
    assert C.load_results(out) == reference[0]
    assert tuple(old_cols) in C.EARLIER_COLUMN_SETS
    pytest.importorskip("pyarrow")  # parquet shards of the earlier columns read the same way
    p = os.path.join(out, "old.parquet")
    C.write_records(p, reference[0][:6], "parquet", tuple(old_cols))
    assert C.read_records(p, tuple(old_cols)) == [{**r, "damaging_by_omf": None} for r in reference[0][:6]]
    with pytest.raises(C.ShardError, match="unexpected columns"):
        C.read_records(p)


def test_a_campaign_of_earlier_columns_flies_no_healthy_twin(monkeypatch, reference):
    """A shard of a campaign without the ``damaging_by_omf`` column flies no healthy twin (it could not
    record one): the same records as today's columns, that label None; today's columns fly one per
    damaging OMF."""
    sp = C.load_spec(spec())
    old_cols = tuple(c for c in C.COLUMN_NAMES if c != "damaging_by_omf")
    assert old_cols in C.EARLIER_COLUMN_SETS
    calls = []
    real = FL.fly_healthy_twin
    monkeypatch.setattr(FL, "fly_healthy_twin", lambda sc, env=None: calls.append(sc.seed) or real(sc, env))
    shards = range(C.n_shards(sp))
    new = [r for k in shards for r in C.run_shard((sp, k))]
    n_dmg = sum(1 for r in new if r["monitor"] == "keep" and r["damaging"])
    assert n_dmg > 0 and len(calls) == n_dmg and new == reference[0]
    calls.clear()
    old = [r for k in shards for r in C.run_shard((sp, k, old_cols))]
    assert calls == []
    assert old == [{**r, "damaging_by_omf": None} for r in reference[0]]
    assert any(r["saveable"] is not None for r in old)  # the onset oracle is still flown


def test_run_suite_order_does_not_depend_on_jobs():
    sc = B.suite_scenarios("smoke", 3)
    a = FL.fly_suite(sc, ["force_fight"], jobs=1, progress=False)
    b = FL.fly_suite(sc, ["force_fight"], jobs=2, progress=False)
    assert a == b and [r["seed"] for r in a[::2]] == [s.seed for s in sc]


def test_cli_errors_and_dry_run(tmp_path, capsys):
    from evaluate.__main__ import main
    p = tmp_path / "s.json"
    p.write_text(json.dumps(spec()))
    assert main(["campaign", str(p), "--backend", "dask", "--out", str(tmp_path / "o")]) == 2
    assert "backend = 'dask' is not allowed" in capsys.readouterr().err
    assert main(["benchmark", "--suite", "smoke", "--n", "1", "--backend", "dask"]) == 2
    assert main(["campaign", str(p), "--dry-run"]) == 0
    assert "12 flights x 2 monitors" in capsys.readouterr().out
    pytest.importorskip("yaml")
    for name, n in (("small", 48), ("certification", 49200), ("monte_carlo", 1000)):
        s = C.load_spec(os.path.join(ROOT, "campaigns", f"{name}.yml"))
        assert s["name"] == name and s["n_flights"] == n


# ---------------------------------------------------------------------------------------------- ray
@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    if started:
        ray.shutdown()


def test_ray_backend_gives_the_same_records(tmp_path, reference, local_ray):
    res = C.run_campaign(spec(), str(tmp_path), backend="ray")
    assert res["backend"] == "ray" and res["workers"] == 2 and res["complete"]
    assert C.load_results(str(tmp_path)) == reference[0]  # exactly
    rows = [json.load(open(os.path.join(d, "summary.json")))["rows"] for d in (str(tmp_path), reference[1]["out_dir"])]
    assert rows[0] == rows[1]  # NaN written as null
    sc = B.suite_scenarios("smoke", 3)
    assert FL.fly_suite(sc, ["force_fight"], progress=False, backend="ray") == \
        FL.fly_suite(sc, ["force_fight"], jobs=2, progress=False)
    # a local pool started from a Ray driver uses a forkserver, and still agrees
    with BK.get_backend("local", jobs=2) as be:
        assert be.map(C.run_shard, [(C.load_spec(spec()), 1)]) == [reference[0][6:12]]


def test_ray_tune_monitor_threshold_on_dev(tmp_path, local_ray):
    pytest.importorskip("ray.tune")
    from evaluate.scaleout import ray_tune
    from evaluate.benchmark.tuning import SWEEPS
    with pytest.raises(ValueError, match=r"search = 'bayes' is not allowed"):
        ray_tune.tune_monitor("force_fight", search="bayes")
    with pytest.raises(ValueError, match="has no tuning space"):
        ray_tune.tune_monitor("keep")
    out = ray_tune.tune_monitor("force_fight", "grid", n=2, out_dir=str(tmp_path))
    assert out["suite"] == "dev" and out["suite_hash"] == B.suite_hash(B.suite_scenarios("dev", 2))
    values = SWEEPS["force_fight"][1]
    assert len(out["trials"]) == len(values) and out["best_params"]["threshold_lbf"] in values
    assert out["best_score"] == max(t["score"] for t in out["trials"])
    # a trial's score is the benchmark's on the same dev scenarios (2000 lbf is the default threshold)
    bench = FL.fly_suite(B.suite_scenarios("dev", 2), ["force_fight"], jobs=1, progress=False)
    trial = next(t for t in out["trials"] if t["params"]["threshold_lbf"] == 2000.0)
    assert trial["score"] == pytest.approx(SC.leaderboard_row([o for o in bench if o["monitor"] == "force_fight"])["score"],
                                           rel=1e-12)
    assert json.load(open(tmp_path / "best_force_fight.json"))["best_params"] == out["best_params"]


# ---------------------------------------------------------------------------------------------- folders and files
def test_kill_and_resume_gives_the_uninterrupted_summary(tmp_path, reference):
    """A campaign process SIGKILLed mid-run (pool workers included), then resumed: the records and
    the summary are the uninterrupted run's (shard size 1: the same flights, 12 shards)."""
    import signal
    import subprocess
    import time
    p = tmp_path / "s.json"
    p.write_text(json.dumps(spec(shard_size=1)))
    out = tmp_path / "k"
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "evaluate", "campaign", str(p), "--out", str(out), "--jobs", "2"],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    shards = out / "shards"
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 120:
            done = [f for f in os.listdir(shards) if C.SHARD_FILE.match(f)] if shards.is_dir() else []
            if done:
                break
            assert proc.poll() is None, "the campaign ended before it could be killed"
            time.sleep(0.005)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    n_before = len([f for f in os.listdir(shards) if C.SHARD_FILE.match(f)])
    assert 1 <= n_before < 12, n_before
    assert not (out / "summary.json").exists()
    res = C.run_campaign(spec(shard_size=1), str(out), jobs=2)
    assert res["complete"] and len(res["skipped"]) >= n_before and len(res["computed"]) == 12 - len(res["skipped"])
    assert C.load_results(str(out)) == reference[0]
    got = json.load(open(out / "summary.json"))["rows"]
    want = json.load(open(os.path.join(reference[1]["out_dir"], "summary.json")))["rows"]
    assert got == want
    assert sorted(os.listdir(shards)) == [f"shard-{k:06d}.csv" for k in range(12)]  # no temporaries left


@pytest.mark.parametrize("name", ["..", ".", "a/b", "a\\b", ".hidden", "-x", "a..b", "x" * 65, "", "caf\u00e9", 3])
def test_campaign_names_are_safe_folder_names(name):
    with pytest.raises(ValueError, match=r"campaign.name = .*a folder name of 1 to 64"):
        C.load_spec(spec(name=name))


def test_rebuild_touches_only_campaign_files(tmp_path):
    out = tmp_path / "o"
    (out / "shards").mkdir(parents=True)
    (out / "shards" / "notes.txt").write_text("mine")
    (out / "summary.csv").write_text("mine too")
    for foreign in ("[1, 2]", '{"name": "not a campaign"}', "{broken"):
        (out / "manifest.json").write_text(foreign)
        with pytest.raises(ValueError, match="is not a campaign manifest.*choose another output folder"):
            C.run_campaign(spec(), str(out), max_shards=0, rebuild=True)
        assert (out / "manifest.json").read_text() == foreign  # never overwritten
    assert (out / "shards" / "notes.txt").read_text() == "mine" and (out / "summary.csv").read_text() == "mine too"
    # orphan shards (no manifest): --rebuild removes the shard files and nothing else
    (out / "manifest.json").unlink()
    (out / "shards" / "shard-000000.csv").write_text("x")
    (out / "shards" / "shard-000001.csv.tmp-77").write_text("x")
    with pytest.raises(ValueError, match="shards without a manifest.json"):
        C.run_campaign(spec(), str(out), max_shards=0)
    C.run_campaign(spec(), str(out), max_shards=0, rebuild=True)
    assert sorted(os.listdir(out / "shards")) == ["notes.txt"]
    assert (out / "summary.csv").read_text() == "mine too"
    # a stale campaign: its shards and summary go, the rest stays
    C.run_campaign(spec(), str(out), jobs=1, max_shards=1)
    C.run_campaign(spec(seed=5), str(out), max_shards=0, rebuild=True)
    assert sorted(os.listdir(out / "shards")) == ["notes.txt"]
    assert C.read_manifest(str(out))["spec_hash"] == C.spec_hash(C.load_spec(spec(seed=5)))


def test_truncated_or_empty_shard_is_a_clear_error(tmp_path, reference):
    import shutil
    out = tmp_path / "r"
    shutil.copytree(reference[1]["out_dir"], out)
    p = out / "shards" / "shard-000001.csv"
    full = p.read_text()
    lines = full.splitlines(keepends=True)
    p.write_text("".join(lines[:-1]))  # one record lost: 5 of 6
    with pytest.raises(C.ShardError, match=r"shard-000001.csv: 5 records .* expected 6 .*delete it and rerun"):
        C.run_campaign(spec(), str(out))
    with pytest.raises(C.ShardError, match="expected 6"):
        C.load_results(str(out))
    p.write_text(full[:len(full) - 30])  # cut inside the last line
    with pytest.raises(C.ShardError, match=r"shard-000001.csv: line 7 has \d+ of 24 columns"):
        C.run_campaign(spec(), str(out))
    p.write_text("")
    with pytest.raises(C.ShardError, match="shard-000001.csv: empty shard file"):
        C.run_campaign(spec(), str(out))
    p.write_text(full)
    from evaluate.outputs import strict
    assert strict(C.run_campaign(spec(), str(out))["rows"]) == strict(reference[1]["rows"])  # NaN as None


def test_spec_files_that_are_not_specs(tmp_path):
    bad = tmp_path / "bad.yml"
    bad.write_text("name: x\nkind: [grid\n")
    with pytest.raises(ValueError, match=r"campaign spec '.*bad.yml': YAML syntax error"):
        C.load_spec(str(bad))
    lst = tmp_path / "list.yml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="must be a mapping with keys from .*got list"):
        C.load_spec(str(lst))
    js = tmp_path / "s.json"
    js.write_text("{")
    with pytest.raises(ValueError, match="JSON syntax error"):
        C.load_spec(str(js))
    huge = spec()
    huge["grid"]["tolerance_draws"] = 10 ** 11
    with pytest.raises(ValueError, match=r"grid.tolerance_draws must be an integer in \[1, 100000000\]"):
        C.load_spec(huge)
    huge["grid"]["tolerance_draws"] = 10 ** 7  # each count allowed, their product too big: (2 x 2 x 2 + 2) x 1e7 + 2
    huge["grid"]["lanes"] = [1, 2]
    with pytest.raises(ValueError, match=r"campaign of 100,000,002 flights: at most 100,000,000 flights"):
        C.load_spec(huge)
    with pytest.raises(ValueError, match=r"campaign.flights must be an integer in \[1, 100000000\]"):
        C.load_spec({"kind": "monte_carlo", "flights": 10 ** 12, "monitors": ["residual"]})


def test_dry_run_imports_no_monitor_and_loads_no_policy(tmp_path, capsys):
    from evaluate.__main__ import main
    marker = tmp_path / "ran"
    pkl = tmp_path / "model.zip"
    pkl.write_bytes(b"PK not a zip; a loader that executes it would be wrong")
    mod = tmp_path / "evil_monitor_mod.py"
    mod.write_text(f"open({str(marker)!r}, 'w').write('imported')\nclass M:\n    name = 'm'\n")
    sys.path.insert(0, str(tmp_path))
    try:
        s = spec(monitors=["force_fight", "evil_monitor_mod:M", f"policy:{pkl}"])
        p = tmp_path / "s.json"
        p.write_text(json.dumps(s))
        assert main(["campaign", str(p), "--dry-run"]) == 0
        assert "12 flights x 4 monitors" in capsys.readouterr().out
        assert not marker.exists() and "evil_monitor_mod" not in sys.modules
        # without --dry-run the spec is built (and would import the module): bad specs still fail in the plan
        bad = spec(monitors=["evil_monitor_mod:1x"])
        p.write_text(json.dumps(bad))
        assert main(["campaign", str(p), "--dry-run"]) == 2
        assert "module:Class needs a dotted module path" in capsys.readouterr().err
        p.write_text(json.dumps(spec(monitors=[f"policy:{tmp_path / 'none.zip'}"])))
        assert main(["campaign", str(p), "--dry-run"]) == 2
        assert "does not exist" in capsys.readouterr().err
    finally:
        sys.path.remove(str(tmp_path))


def test_a_benchmark_is_a_campaign_over_a_fixed_suite(tmp_path):
    """kind: suite flies a benchmark suite's scenarios through the same flights and scoring: the
    campaign's overall row of each monitor is the benchmark's leaderboard row."""
    s = C.load_spec({"kind": "suite", "suite": "smoke", "monitors": ["force_fight"], "shard_size": 5})
    assert C.scenarios(s) == B.suite_scenarios("smoke") and s["n_flights"] == 12
    res = C.run_campaign(s, str(tmp_path / "c"), jobs=2)
    bench = {r["monitor"]: r for r in SC.leaderboard(FL.fly_suite(B.suite_scenarios("smoke"), ["force_fight"], jobs=2))}
    for m in ("keep", "force_fight"):
        got = next(r for r in res["rows"] if r["monitor"] == m and r["group_by"] == "all")
        for k, v in bench[m].items():
            if k != "monitor":
                assert got[k] == pytest.approx(v, rel=1e-12, nan_ok=True), (m, k)
    with pytest.raises(ValueError, match=r"campaign.suite = 'nope' is not allowed; allowed: \['smoke'"):
        C.load_spec({"kind": "suite", "suite": "nope"})
    with pytest.raises(ValueError, match="campaign.grid does not apply to kind 'suite'"):
        C.load_spec({"kind": "suite", "suite": "smoke", "grid": {}})
