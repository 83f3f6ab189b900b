"""python -m train.reproduce: a card's recipe run again as one timed job (train/reproduce.py), and
the keep-flight cache that runs side by side share (train.supervised.cached_flights)."""
import json
import os
import shutil
import threading

import numpy as np
import pytest

from train import reproduce as RP

TINY = ["python -m train --algo supervised --minutes 5 --updates 3 --data-scale 0.01 --window-frames 125 --seed 0 "
        "--data data --out runs/a",
        "python -m train --algo supervised --minutes 5 --updates 3 --data-scale 0.01 --window-frames 125 --seed 1 "
        "--data data --out runs/b",
        "python -m train --algo ensemble --members runs/a,runs/b --data data --out runs/ens"]


def _card(folder, commands, **extra):
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "detector.json"), "w") as fh:
        json.dump({"name": os.path.basename(folder), "reproduce": {"commands": commands}, **extra}, fh)
    return str(folder)


def test_recipe_order_and_refusals(tmp_path):
    cmds = RP.recipe({"reproduce": {"commands": TINY}})
    assert [c[:3] for c in cmds] == [["python", "-m", "train"]] * 3
    assert RP.dependencies(cmds) == [set(), set(), {0, 1}]  # the ensemble waits for its members only
    assert RP.option(cmds[2], "--members") == "runs/a,runs/b"
    assert RP.option(RP.with_option(cmds[0], "--data", "/x"), "--data") == "/x"
    assert RP.option(RP.with_option(["python", "-m", "train", "--data=d"], "--data", "/x"), "--data") == "/x"
    assert RP.recipe({"command": ["python", "-m", "train", "--algo", "supervised", "--out", "o"]})[0][-1] == "o"
    with pytest.raises(ValueError, match="no command to train it again"):
        RP.recipe({"name": "x"})
    with pytest.raises(ValueError, match="is not a 'python -m train ...' command; only those are run"):
        RP.recipe({"reproduce": {"commands": ["rm -rf /tmp/x --out y"]}})
    with pytest.raises(ValueError, match="has no --out"):
        RP.recipe({"reproduce": {"commands": ["python -m train --algo supervised"]}})
    card = _card(tmp_path / "card", TINY)
    for kw, msg in [({"jobs": 0}, r"--jobs must be an integer in \[1, 16\], got 0"),
                    ({"data": str(tmp_path / "none")}, "--data .* is not a folder")]:
        with pytest.raises(ValueError, match=msg):
            RP.run(card, str(tmp_path / "out"), log=lambda *a: None, **kw)
        assert not os.path.exists(tmp_path / "out")  # refused before any folder is made
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("x")
    with pytest.raises(ValueError, match="--out .* is not empty"):
        RP.run(card, str(tmp_path / "full"), log=lambda *a: None)
    with pytest.raises(ValueError, match="no detector.json"):
        RP.run(str(tmp_path), str(tmp_path / "out"), log=lambda *a: None)
    assert RP.run(card, str(tmp_path / "out"), dry_run=True, log=lambda *a: None)["status"] == "dry run"
    assert not os.path.exists(tmp_path / "out")


def test_default_jobs_fit_the_recipes_torch_threads_in_the_cores(tmp_path, monkeypatch):
    """Two 2-thread trainings side by side on 2 cores ran 6-8x slower in all than one (train.speed):
    by default the recipe runs as many commands at a time as the cores hold at its threads, and an
    explicit --jobs that oversubscribes them is run with a warning."""
    monkeypatch.setattr(RP, "usable_cores", lambda: 2)
    assert [RP.torch_threads(c) for c in RP.recipe({"reproduce": {"commands": TINY}})] == [2, 2, 1]
    one = [c.replace("--seed", "--torch-threads 1 --seed") if "supervised" in c else c for c in TINY]
    for cmds, jobs in ((TINY, 1), (one, 2)):
        lines = []
        rec = RP.run(_card(tmp_path / f"c{jobs}", cmds), str(tmp_path / "o"), dry_run=True, log=lines.append)
        assert (rec["jobs"], rec["cores"]) == (jobs, 2) and not any("warning" in x for x in lines)
    lines = []
    rec = RP.run(_card(tmp_path / "c1", TINY), str(tmp_path / "o"), jobs=2, dry_run=True, log=lines.append)
    assert rec["jobs"] == 2 and rec["torch_threads"] == [2, 2, 1]
    assert any(x.startswith("warning: --jobs 2 x 2 torch threads is more threads than the 2 core(s)") for x in lines)
    bad = [c.replace("--seed 0", "--torch-threads 0 --seed 0") for c in TINY]
    with pytest.raises(ValueError, match=r"has --torch-threads '0'; allowed: an integer >= 1"):
        RP.run(_card(tmp_path / "bad", bad), str(tmp_path / "ob"), log=lambda *a: None)
    assert not os.path.exists(tmp_path / "ob")


def test_cache_is_recorded_once_by_runs_side_by_side(tmp_path):
    from train.supervised import cached_flights
    from train import detector as D
    from evaluate.benchmark.suites import suite_scenarios
    made, logs = [], []
    tiny = D.fly_keep(suite_scenarios("dev", 2), family="dev")
    gate = threading.Event()

    def make():
        made.append(1)
        gate.wait(60)  # the second run arrives while the first records
        return tiny

    out = [None, None]

    def worker(j):
        out[j] = cached_flights(str(tmp_path), "x", make, logs.append)

    t = [threading.Thread(target=worker, args=(j,)) for j in (0, 1)]
    t[0].start()
    while not made:  # the first holds the lock and records
        pass
    t[1].start()
    for _ in range(6000):  # until the second is waiting for the lock (at most 60 s)
        if any("is being recorded by another run; waiting for it" in m for m in logs):
            break
        threading.Event().wait(0.01)
    gate.set()
    for th in t:
        th.join()
    assert made == [1] and D.Flights.load(str(tmp_path / "x.npz")).frames.shape == tiny.frames.shape
    assert np.array_equal(out[0].frames, out[1].frames)
    assert any("is being recorded by another run; waiting for it" in m for m in logs)
    assert any(m.startswith("loading") for m in logs)


def test_tiny_recipe_runs_side_by_side_and_rebuilds_the_same_weights(tmp_path):
    from evaluate.benchmark.stress import family_scenarios
    from evaluate.benchmark.suites import suite_scenarios
    from monitors.learned import LearnedMonitor
    from train import detector as D
    data = tmp_path / "data"
    data.mkdir()
    # tiny tuning flights under the names the commands load (the recipe's own would be 1,050 flights)
    D.fly_keep(suite_scenarios("dev", 6), family="dev").save(str(data / "dev.npz"))
    D.fly_keep(family_scenarios("stress_dev", 0.01), family="stress_dev").save(str(data / "stress_dev.npz"))
    first = RP.run(_card(tmp_path / "card", TINY), str(tmp_path / "r1"), jobs=2, data=str(data), log=lambda *a: None)
    assert first["status"] == "done", first
    rows = first["commands"]
    assert [r["returncode"] for r in rows] == [0, 0, 0]
    assert rows[1]["start_s"] < rows[0]["end_s"]  # the members side by side
    assert rows[2]["start_s"] >= max(rows[0]["end_s"], rows[1]["end_s"])  # the ensemble after both
    assert first["total_s"] >= rows[2]["end_s"] and "against_card" not in first  # the card had no weights
    assert os.path.isfile(data / "train_x0.01.npz")  # recorded once, in the shared cache
    built = tmp_path / "r1" / "runs" / "ens"
    assert LearnedMonitor(str(built)).window_frames == 125
    assert json.load(open(tmp_path / "r1" / "reproduce.json"))["status"] == "done"
    # the rebuilt ensemble as a card: the same recipe again gives the same weights and rule
    shutil.copytree(built, tmp_path / "card2")
    card = json.load(open(tmp_path / "card2" / "detector.json"))
    card["reproduce"] = {"commands": TINY}
    json.dump(card, open(tmp_path / "card2" / "detector.json", "w"))
    second = RP.run(str(tmp_path / "card2"), str(tmp_path / "r2"), jobs=1, data=str(data), log=lambda *a: None)
    diff = second["against_card"]
    assert second["status"] == "done" and diff["arrays_compared"] > 0 and not diff["arrays_in_one_only"]
    assert diff["max_abs_weight_difference"] == 0.0 and diff["same_rule"]
    assert diff["by_member"] == {"member0": 0.0, "member1": 0.0}


def test_a_failed_command_stops_the_recipe_and_keeps_the_times(tmp_path):
    bad = ["python -m train --algo supervised --minutes -1 --data data --out runs/a",
           "python -m train --algo ensemble --members runs/a,runs/b --data data --out runs/ens"]
    rec = RP.run(_card(tmp_path / "card", bad), str(tmp_path / "r"), jobs=2, log=lambda *a: None)
    assert rec["status"].startswith("command [0] failed (exit 2)")
    assert rec["commands"][0]["returncode"] == 2 and rec["commands"][1]["start_s"] is None
    saved = json.load(open(tmp_path / "r" / "reproduce.json"))
    assert saved["status"] == rec["status"]
    assert "--minutes must be a number in (0, 600]" in open(tmp_path / "r" / "command_0.log").read()
    assert RP.main([str(tmp_path / "card"), "--out", str(tmp_path / "r3")]) == 1


def test_combined_recipe_from_member_cards():
    """The ensemble / gated tools write the from-scratch recipe into their card: each member's own
    command, its --data and --out made relative, then the combining command, whose members are those
    outs; none when a member is not self-contained (a fine-tuned network needs its chain)."""
    def member(seed, out, algo="supervised"):
        return {"name": f"m{seed}", "command": ["python", "-m", "train", "--algo", algo, "--seed", str(seed),
                                                "--data", "/abs/data", "--out", out]}
    cards = [member(0, "/w/runs/vr/s0"), member(1, "/w/runs/x/s1"), member(2, "/w/other/s0")]
    rec = RP.combined_recipe(cards, "ensemble", ("dev", "stress_dev"), "/tmp/ens6")
    cmds = RP.recipe({"reproduce": rec})
    assert [RP.option(c, "--out") for c in cmds] == ["runs/s0", "runs/s1", "runs/s0_2", "runs/ens6"]
    assert all(RP.option(c, "--data") == "data" for c in cmds)
    assert RP.option(cmds[-1], "--members") == "runs/s0,runs/s1,runs/s0_2"
    assert RP.option(cmds[-1], "--tuning-suites") == "dev,stress_dev"
    assert RP.option(cmds[1], "--seed") == "1" and RP.dependencies(cmds)[-1] == {0, 1, 2}
    gated = RP.recipe({"reproduce": RP.combined_recipe(cards[:2], "gated", ("dev",), "g", {"isolator": [1],
                                                                                             "gate": [0]})})
    assert (RP.option(gated[-1], "--isolator"), RP.option(gated[-1], "--gate")) == ("runs/s1", "runs/s0")
    assert RP.combined_recipe(cards + [member(3, "/w/ft", "finetune")], "ensemble", ("dev",), "e") is None
    assert RP.combined_recipe(cards + [{"name": "no command"}], "ensemble", ("dev",), "e") is None


def test_sigterm_stops_the_commands_and_writes_the_times(tmp_path):
    """A background run ignores SIGINT; SIGTERM stops the runner and the commands still running, and
    reproduce.json says 'stopped' with their times so far."""
    import signal
    import subprocess
    import sys
    import time
    slow = ["python -m train --algo supervised --minutes 5 --data-scale 0.01 --data data --out runs/a"]
    card = _card(tmp_path / "card", slow)
    out = tmp_path / "r"
    p = subprocess.Popen([sys.executable, "-m", "train.reproduce", card, "--out", str(out)],
                         cwd=os.path.join(os.path.dirname(__file__), ".."))
    for _ in range(600):  # until the command has started (at most 60 s)
        if (out / "reproduce.json").exists():
            break
        time.sleep(0.1)
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    assert p.wait(60) == 1
    rec = json.load(open(out / "reproduce.json"))
    assert rec["status"] == "stopped" and rec["commands"][0]["returncode"] == "stopped" and rec["total_s"] > 0
    assert not os.path.exists(out / "runs" / "a" / "detector.json")
