"""python -m train.speed: the training rate of a detector network alone and side by side."""
import json

import pytest

pytest.importorskip("torch")
from train import speed as S  # noqa: E402


def test_layouts_cover_every_split_of_the_threads():
    assert S.layouts(1) == [(1, 1), (2, 1)]
    two = S.layouts(2)
    assert two[0] == (1, 2) and sorted(two) == [(1, 1), (1, 2), (2, 1), (2, 2), (3, 1), (4, 1)]


def test_measure_times_each_layout_in_processes_started_together(tmp_path):
    out = S.measure(30, "base", cores=1, log=lambda *a: None)
    rows = out["layouts"]
    assert [(r["processes"], r["torch_threads"]) for r in rows] == [(1, 1), (2, 1)]
    assert [len(r["updates_per_s_each"]) for r in rows] == [1, 2]
    assert all(x > 0 for r in rows for x in r["updates_per_s_each"])
    assert rows[0]["ratio_to_one_training_on_all_cores"] == 1.0
    # in all: over the span of both loops, so at most the sum of the two rates
    assert 0 < rows[1]["updates_per_s_in_all"] <= sum(rows[1]["updates_per_s_each"]) + 0.02
    assert out["fastest"]["processes"] in (1, 2)


def test_speed_refuses_bad_input_before_any_work(tmp_path, capsys):
    with pytest.raises(ValueError, match=r"--updates must be an integer in \[30, 100000\], got 5"):
        S.measure(5)
    with pytest.raises(ValueError, match="--channel-set must be one of"):
        S.measure(30, "nope")
    (tmp_path / "d").mkdir()
    assert S.main(["--json", str(tmp_path / "d")]) == 2
    assert "--json" in capsys.readouterr().err


def test_a_failing_training_is_an_error_not_a_hang(tmp_path, monkeypatch):
    """A training that cannot start breaks the layout's barrier and is reported, named by its layout."""
    def broken_load(path):
        raise OSError("no such flights")
    import train.detector as D
    monkeypatch.setattr(D.Flights, "load", staticmethod(broken_load))
    import multiprocessing as mp
    ctx = mp.get_context("fork")  # the patch reaches a forked child only
    barrier, queue = ctx.Barrier(2), ctx.Queue()
    procs = [ctx.Process(target=S._train, args=("x", "base", 1, 30, barrier, queue)) for _ in range(2)]
    for p in procs:
        p.start()
    with pytest.raises(RuntimeError, match=r"layout 2 x 1 failed: OSError: no such flights"):
        S._spans(procs, queue, "2 x 1")
