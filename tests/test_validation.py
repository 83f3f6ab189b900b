"""One test per validation row (docs/references.md#validation-contract): the calibrated model in its band.

Rows the model cannot reach stay failing, with their reason in docs/validation.md and in
``evaluate.model.validate.KNOWN_MISSES``: their tests are strict xfails, so a row that starts to pass
(or a new row that fails) turns the suite red. No band is widened here.

The table lives in ``evaluate.model.validate.ROWS``. ``test_rows_are_the_contract`` cross-checks it against
the external contract the rows were copied from, the project's validation notes
(``shared/reference/VALIDATION.md`` in the directory that holds this checkout), when that file exists, and skips
otherwise: a clone of the repository alone has the rows and their sources in docs/references.md.
This is the one file allowed to name that path (tests/test_references.py).
"""
import json
import math
import os
import re

import pytest

from evaluate.model import validate as V
from hydro_env import PlantParameters, calibrated

ROW_IDS = [r[0] for r in V.ROWS]
HERE = os.path.dirname(os.path.abspath(__file__))
VALIDATION_MD = os.path.join(HERE, "..", "..", "shared", "reference", "VALIDATION.md")


@pytest.fixture(scope="module")
def records():
    recs, elapsed = V.compute_rows(jobs=2)
    return {r["id"]: r for r in recs}


@pytest.mark.parametrize("rid", ROW_IDS)
def test_row_in_band(records, rid):
    r = records[rid]
    lo, hi = r["band"]
    inside = math.isfinite(r["value"]) and lo <= r["value"] <= hi
    if rid in V.KNOWN_MISSES:
        if inside:
            pytest.fail(f"{rid} = {r['value']:.4g} is now inside {r['band']}: remove it from KNOWN_MISSES")
        pytest.xfail(f"{rid} = {r['value']:.4g} outside {r['band']}: {V.KNOWN_MISSES[rid]}")
    assert inside, f"{rid} = {r['value']:.4g} {r['unit']} outside its band {r['band']}"


def test_record_format(records, tmp_path):
    path = tmp_path / "v.json"
    with open(path, "w") as fh:
        json.dump(list(records.values()), fh)
    loaded = json.load(open(path))
    assert [r["id"] for r in loaded] == ROW_IDS
    for r in loaded:
        assert set(r) >= {"id", "value", "unit", "thesis", "band", "pass", "literal_value"}
        assert r["pass"] == (r["band"][0] <= r["value"] <= r["band"][1])


def test_rows_are_the_contract():
    """ids, published values and bands exactly as in the external VALIDATION.md (skipped without it)."""
    if not os.path.exists(VALIDATION_MD):
        pytest.skip("shared/reference/VALIDATION.md not beside the checkout")
    table = {}
    for line in open(VALIDATION_MD, encoding="utf-8"):
        m = re.match(r"\|\s*([A-Z0-9_]+)\s*\|\s*([^|]*)\|\s*([^|]*)\|\s*([^|]*)\|\s*([^|]*)\|", line)
        if m and m.group(1) != "id":
            lo, hi = (float(x) for x in m.group(5).split(".."))
            table[m.group(1)] = (m.group(4).strip(), (lo, hi))
    for rid, _unit, thesis, band in V.ROWS:
        assert rid in table, rid
        assert table[rid][0] == thesis, rid
        assert table[rid][1] == band, rid


def test_step_rows_converge_when_the_step_is_halved():
    """Numerics: halving the sub-step moves no step row by more than 1 % (docs/validation.md)."""
    base = calibrated()
    coarse = PlantParameters(base)
    fine = PlantParameters(base, substep_s=coarse.values["substep_s"] / 2)
    for cmd, hm in ((15.0, 0.0), (-25.0, 0.0), (15.0, -V.HALF_MAX_HINGE_MOMENT_INLBF)):
        a, _ = V.run_step(coarse, cmd, hm)
        b, _ = V.run_step(fine, cmd, hm)
        for key in ("td_s", "tr_s", "sse_deg", "rate_deg_s"):
            assert b[key] == pytest.approx(a[key], rel=0.01), (cmd, hm, key)


def test_report_is_pinned(records):
    """Every row's value (calibrated and literal parameters) as in tests/data/validation_pinned.json:
    a refactoring must not move the validation report (bands say what is acceptable, this says what
    the model gives)."""
    with open(os.path.join(HERE, "data", "validation_pinned.json")) as fh:
        pinned = json.load(fh)["rows"]
    assert sorted(pinned) == sorted(records)
    for rid, want in pinned.items():
        for k in ("value", "literal_value"):
            if want[k] is None:  # not measurable (NaN, stored as null)
                assert math.isnan(records[rid][k]), (rid, k)
            else:
                assert records[rid][k] == pytest.approx(want[k], rel=1e-9, abs=1e-12), (rid, k)
