"""Declared Monte-Carlo and grid campaigns, sharded, resumable, on a process pool or a Ray cluster.

``python -m evaluate campaign campaigns/small.yml --out results/small [--backend local|ray]``

A campaign spec (YAML or JSON, or a dict; format in docs/scaleout.md) declares its flights:

* ``kind: grid``: every failure x lane x frequency x amplitude x waveform x onset x phase x
  tolerance draw x flight condition, plus ``healthy_flights`` healthy flights per condition. A
  *tolerance draw* ``d`` of a condition is one scenario of that condition's generator (its
  tolerances, manoeuvres, hinge moment and sensor-noise seed), the same for every grid point: the
  grid points are compared on common random numbers.
* ``kind: monte_carlo``: ``flights`` scenarios per condition drawn by its generator
  (hydro_env.scenarios.ScenarioGenerator, whose settings the condition gives).

Every flight is flown by each monitor and by the "keep" reference (never passivates: it tells
which OMFs are damaging). Flight ``i`` is built from the spec and ``i`` alone (seeds are sha256 of
``"{seed}/{condition}/..."``), inside the worker that flies it: a shard ships as (spec, shard index),
never as scenario lists, so a million-flight campaign costs the driver nothing to expand, and the
records do not depend on the backend, the number of workers or the order shards finish in.

Shards of ``shard_size`` flights are written as ``OUT/shards/shard-NNNNNN.{csv,parquet}`` (atomic
rename) as they finish; ``OUT/manifest.json`` holds the spec and its hash. A rerun skips every shard
file present, so an interrupted campaign continues where it stopped; a changed spec is refused
(``rebuild=True`` / ``--rebuild`` discards the old shards). When every shard exists the summary is
written: ``OUT/summary.json`` and ``summary.csv`` (and ``summary.parquet`` for parquet campaigns),
the benchmark metrics (docs/benchmark.md) per monitor, over all flights and per ``group_by`` group.
"""
from __future__ import annotations

import csv
import dataclasses
import functools
import hashlib
import json
import math
import os
import re
import sys
import time
from typing import Any, Mapping

import numpy as np

from hydro_env.checks import as_list, choice, choices, integer, known_keys, number
from hydro_env.env import ElevatorOMFEnv
from hydro_env.scenarios import (MAX_OMF_AMPLITUDE, MAX_OMF_FREQUENCY_HZ, OMF_KINDS, WAVEFORMS, Scenario,
                                 ScenarioGenerator)
from monitors.registry import build_monitor, check_monitor_spec, monitor_specs

from ..benchmark.flights import fly_scenarios
from ..benchmark.scoring import Tally
from ..benchmark.suites import SUITES, suite_scenarios
from ..outputs import atomic_write_csv, atomic_write_json, check_output_dir
from .backends import check_backend, get_backend

CAMPAIGN_KINDS = ("grid", "monte_carlo", "suite")
FORMATS = ("csv", "parquet")
SPEC_KEYS = ("name", "description", "kind", "suite", "monitors", "seed", "shard_size", "format", "flight", "conditions",
             "grid", "flights", "summary", "execution")
GRID_KEYS = ("failures", "lanes", "frequencies_hz", "amplitudes", "waveforms", "onsets_s", "phases_rad",
             "tolerance_draws", "healthy_flights")
SUMMARY_KEYS = ("group_by",)
EXECUTION_KEYS = ("backend", "jobs", "address", "runtime_env")
MONITOR_KEYS = ("name", "label", "params")
GROUP_COLUMNS = ("condition", "kind", "lane", "frequency_hz", "amplitude", "waveform", "onset_s")
DEFAULT_GROUP_BY = ([], ["kind"], ["condition"])

# one record = one flight under one monitor; (name, type, nullable)
COLUMNS = (
    ("flight", int, False), ("condition", str, False), ("draw", int, False), ("monitor", str, False),
    ("seed", int, False), ("kind", str, True), ("lane", int, True), ("onset_s", float, True),
    ("frequency_hz", float, True), ("amplitude", float, True), ("waveform", str, True),
    ("flight_s", float, False), ("budget_used", float, False), ("passivated_1", bool, False),
    ("passivated_2", bool, False), ("detected", bool, False), ("detection_time_s", float, True),
    ("wrong_lane", bool, False), ("false_passivation", bool, False), ("early_passivation", bool, False),
    ("structure_spent", bool, False), ("damaging", bool, False), ("saveable", bool, True),
    ("damaging_by_omf", bool, True),
)
COLUMN_NAMES = tuple(c[0] for c in COLUMNS)
# a campaign keeps the columns its manifest was created with: one begun before a column was added
# is resumed, read and summarised without it (its records say None there, the summary counts 0 / 0)
EARLIER_COLUMN_SETS = (
    ("flight", "condition", "draw", "monitor", "seed", "kind", "lane", "onset_s", "frequency_hz", "amplitude",
     "waveform", "flight_s", "budget_used", "passivated_1", "passivated_2", "detected", "detection_time_s",
     "wrong_lane", "false_passivation", "early_passivation", "structure_spent", "damaging", "saveable"),
)
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")  # a campaign name is a folder name
MAX_CAMPAIGN_FLIGHTS = 100_000_000  # ~1e7 CPU-s of 4 s flights: a large cluster's week
MANIFEST_KEYS = ("name", "spec_hash", "n_flights", "n_shards", "format", "columns")
SHARD_FILE = re.compile(r"^shard-\d{6}\.(csv|parquet)$")
SHARD_TMP_FILE = re.compile(r"^shard-\d{6}\.(csv|parquet)\.tmp-\d+$")


# ---------------------------------------------------------------------------------------------- spec
def _monitors(x, build: bool = True) -> list[dict]:
    """[{"label", "spec", "params"}], "keep" first. Entries: a name / module:Class / policy:FILE, or
    {name, label, params} with constructor keyword arguments. ``build``: construct each one now
    (fail fast); else only check the names' form (a dry run imports no module:Class, loads no policy)."""
    if x == "all" or isinstance(x, str):
        x = monitor_specs(x)
    out = [{"label": "keep", "spec": "keep", "params": {}}]
    for i, m in enumerate(as_list("monitors", x)):
        if isinstance(m, str):
            m = {"name": m}
        known_keys(f"monitors[{i}]", m, MONITOR_KEYS, noun="key")
        if not isinstance(m.get("name"), str):
            raise ValueError(f"monitors[{i}]: 'name' (a built-in name, module:Class or policy:FILE) is required")
        params = dict(m.get("params") or {})
        if params and m["name"].startswith("policy:"):
            raise ValueError(f"monitors[{i}]: params do not apply to a policy ({m['name']!r})")
        label = str(m.get("label") or m["name"])
        if m["name"] == "keep" and not params:
            continue
        if any(o["label"] == label for o in out):
            raise ValueError(f"monitors[{i}]: label {label!r} is used twice; give each entry its own 'label'")
        out.append({"label": label, "spec": m["name"], "params": params})
    for m in out:
        if build:
            build_monitor(m)  # fail fast, here, on a bad name or parameter
        else:
            check_monitor_spec(m["spec"])
    return out


def _generator_kwargs(where: str, base: Mapping, over: Mapping) -> dict:
    allowed = [f.name for f in dataclasses.fields(ScenarioGenerator)]
    known_keys(where, over, allowed, noun="key")
    kw = {**base, **over}
    try:
        ScenarioGenerator(**kw)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from exc
    return _plain(kw)


def _plain(x):
    """YAML/JSON-plain copy: tuples to lists, numpy scalars to Python."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def load_spec(source, build_monitors: bool = True) -> dict:
    """A spec from a path (``.yml``/``.yaml`` needs PyYAML, ``.json``), a YAML/JSON string or a
    dict, validated and normalised (:func:`normalise`; ``build_monitors=False``: the monitors'
    names are checked, no module:Class is imported and no policy file loaded)."""
    if isinstance(source, Mapping):
        return normalise(source, build_monitors)
    text = str(source)
    is_path = os.path.exists(text)
    if is_path:
        with open(text) as fh:
            body = fh.read()
    elif "\n" not in text and text.endswith((".yml", ".yaml", ".json")):
        raise ValueError(f"campaign spec file {text!r} does not exist")
    else:
        body = text
    where = f"campaign spec {text!r}" if is_path else "campaign spec"
    if is_path and text.endswith(".json"):
        try:
            raw = json.loads(body)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{where}: JSON syntax error: {exc}") from None
    else:
        try:
            import yaml
        except ImportError as exc:
            raise ImportError("YAML campaign specs need PyYAML (pip install pyyaml, or the ray extra: "
                              "pip install -e '.[ray]'); a .json spec needs nothing") from exc
        try:
            raw = yaml.safe_load(body)
        except yaml.YAMLError as exc:
            raise ValueError(f"{where}: YAML syntax error: {' '.join(str(exc).split())}") from None
    if not isinstance(raw, Mapping):
        raise ValueError(f"{where} must be a mapping with keys from {list(SPEC_KEYS)}, got {type(raw).__name__}")
    return normalise(raw, build_monitors)


def normalise(raw: Mapping, build_monitors: bool = True) -> dict:
    """Validate a spec and fill its defaults; ValueError naming the key and the allowed values."""
    known_keys("campaign", raw, SPEC_KEYS, noun="key")
    kind = choice("campaign.kind", raw.get("kind"), CAMPAIGN_KINDS)
    name = raw.get("name", "campaign")
    if not isinstance(name, str) or not NAME_PATTERN.match(name) or ".." in name:
        raise ValueError(f"campaign.name = {name!r}: a folder name of 1 to 64 letters, digits, '.', '_' or '-', "
                         f"starting with a letter or digit, without '..' (pattern {NAME_PATTERN.pattern})")
    fmt = choice("campaign.format", raw.get("format", "csv"), FORMATS)
    spec: dict[str, Any] = {
        "name": name, "description": str(raw.get("description", "")), "kind": kind,
        "seed": integer("campaign.seed", raw.get("seed", 0), 0, 2 ** 63 - 1),
        "shard_size": integer("campaign.shard_size", raw.get("shard_size", 50), 1, 10 ** 7),
        "format": fmt, "monitors": _monitors(raw.get("monitors", "all"), build_monitors),
    }
    if kind == "suite":  # a fixed benchmark suite, flown as a campaign: the benchmark's leaderboard per group
        for k in ("flight", "conditions", "grid", "flights"):
            if k in raw:
                raise ValueError(f"campaign.{k} does not apply to kind 'suite' (its flights are the suite's)")
        suite = raw.get("suite")
        if suite not in SUITES:
            raise ValueError(f"campaign.suite = {suite!r} is not allowed; allowed: {list(SUITES)}")
        spec.update(suite=suite, flight={}, conditions={suite: {}})
        raw = {**raw, "conditions": {suite: {}}}
    elif "suite" in raw:
        raise ValueError("campaign.suite applies to kind 'suite' only")
    flight = raw.get("flight") or {}
    spec["flight"] = _generator_kwargs("campaign.flight", {}, flight)
    conds = raw.get("conditions") or {"default": {}}
    if not isinstance(conds, Mapping):
        raise ValueError("campaign.conditions must be a non-empty mapping: condition name -> generator settings "
                         "(hydro_env.scenarios.ScenarioGenerator fields)")
    spec["conditions"] = {}
    for c, over in conds.items():
        if not isinstance(c, str) or not c or "/" in c:
            raise ValueError(f"campaign.conditions: a condition name must be a non-empty string without '/', got {c!r}")
        spec["conditions"][c] = _generator_kwargs(f"campaign.conditions[{c!r}]", spec["flight"], over or {})
    if kind == "grid":
        if "flights" in raw:
            raise ValueError("campaign.flights applies to kind 'monte_carlo'; a grid has 'grid' "
                             f"(keys {list(GRID_KEYS)})")
        g = raw.get("grid")
        if g is None:
            raise ValueError(f"campaign.grid (keys {list(GRID_KEYS)}) is required for kind 'grid'")
        known_keys("campaign.grid", g, GRID_KEYS, noun="key")
        failures = choices("grid.failures", g.get("failures", list(OMF_KINDS)), OMF_KINDS)
        lanes = choices("grid.lanes", g.get("lanes", [1, 2]), (1, 2))
        freqs = [number(f"grid.frequencies_hz[{i}]", f, 0.0, MAX_OMF_FREQUENCY_HZ, lo_open=True)
                 for i, f in enumerate(as_list("grid.frequencies_hz", g.get("frequencies_hz", [1.0])))]
        oscillating = [f for f in failures if f != "spring_rupture"]
        amps_raw = g.get("amplitudes")
        if amps_raw is None and oscillating:
            raise ValueError(f"grid.amplitudes is required (a list, or a mapping failure -> list for "
                             f"{oscillating}; mA for electrical, in for LVDT)")
        amps = {}
        for f in oscillating:
            if isinstance(amps_raw, Mapping):
                known_keys("grid.amplitudes", amps_raw, oscillating, noun="key")
                if f not in amps_raw:
                    raise ValueError(f"grid.amplitudes: missing {f!r} (needed for every failure of grid.failures "
                                     f"except spring_rupture: {oscillating})")
                vals, where = amps_raw[f], f"grid.amplitudes[{f!r}]"
            else:
                vals, where = amps_raw, "grid.amplitudes"
            amps[f] = [number(f"{where}[{i}] (for {f})", a, 0.0, MAX_OMF_AMPLITUDE[f])
                       for i, a in enumerate(as_list(where, vals))]
        waveforms = choices("grid.waveforms", g.get("waveforms", ["sine"]), WAVEFORMS)
        durations = [c["duration_s"] if "duration_s" in c else 10.0 for c in spec["conditions"].values()]
        dmin = min(durations)
        onsets = [number(f"grid.onsets_s[{i}]", o, 0.0, dmin)
                  for i, o in enumerate(as_list("grid.onsets_s", g.get("onsets_s", [round(0.2 * dmin, 6)])))]
        phases = [number(f"grid.phases_rad[{i}]", p, -2 * math.pi, 2 * math.pi)
                  for i, p in enumerate(as_list("grid.phases_rad", g.get("phases_rad", [0.0])))]
        spec["grid"] = {"failures": failures, "lanes": lanes, "frequencies_hz": freqs, "amplitudes": amps,
                        "waveforms": waveforms, "onsets_s": onsets, "phases_rad": phases,
                        "tolerance_draws": integer("grid.tolerance_draws", g.get("tolerance_draws", 1), 1,
                                                   MAX_CAMPAIGN_FLIGHTS),
                        "healthy_flights": integer("grid.healthy_flights", g.get("healthy_flights", 0), 0,
                                                   MAX_CAMPAIGN_FLIGHTS)}
    elif kind == "monte_carlo":
        if "grid" in raw:
            raise ValueError("campaign.grid applies to kind 'grid'; a monte_carlo campaign has 'flights'")
        if "flights" not in raw:
            raise ValueError("campaign.flights (flights per condition, an integer >= 1) is required for kind "
                             "'monte_carlo'")
        spec["flights"] = integer("campaign.flights", raw["flights"], 1, MAX_CAMPAIGN_FLIGHTS)
    summ = raw.get("summary") or {}
    known_keys("campaign.summary", summ, SUMMARY_KEYS, noun="key")
    group_by = []
    for i, gb in enumerate(summ.get("group_by", [list(x) for x in DEFAULT_GROUP_BY])):
        gb = [] if gb is None or gb in ("all", "", [], ()) else as_list(f"summary.group_by[{i}]", gb)
        group_by.append(choices(f"summary.group_by[{i}]", gb, GROUP_COLUMNS) if gb else [])
    spec["summary"] = {"group_by": group_by}
    ex = raw.get("execution") or {}
    known_keys("campaign.execution", ex, EXECUTION_KEYS, noun="key")
    spec["execution"] = {
        "backend": check_backend(ex.get("backend", "local")),
        "jobs": None if ex.get("jobs") is None else integer("execution.jobs", ex["jobs"], 1, MAX_CAMPAIGN_FLIGHTS),
        "address": ex.get("address"), "runtime_env": ex.get("runtime_env"),
    }
    lay = _Layout(spec)
    if len(lay) > MAX_CAMPAIGN_FLIGHTS:
        raise ValueError(f"campaign of {len(lay):,} flights: at most {MAX_CAMPAIGN_FLIGHTS:,} flights are allowed "
                         f"(split it into several campaigns)")
    spec["n_flights"] = len(lay)
    # build the first and last flight of every block here: a bad combination fails now, not in a worker
    for start, size, *_ in lay.blocks:
        for i in {start, start + size - 1}:
            lay.scenario(i)
    return spec


def spec_hash(spec: Mapping) -> str:
    """sha256 of what decides the records: the normalised spec without ``execution`` and
    ``description`` (where and how it runs does not change a result)."""
    core = {k: v for k, v in spec.items() if k not in ("execution", "description")}
    return hashlib.sha256(json.dumps(_plain(core), sort_keys=True).encode()).hexdigest()[:20]


def derive_seed(seed: int, *parts) -> int:
    """A 63-bit scenario seed from the campaign seed and a path of names and indices."""
    key = "/".join(str(p) for p in (seed, *parts))
    return int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "big") >> 1


# ---------------------------------------------------------------------------------------------- flights
class _Layout:
    """Flight index <-> (condition, failure, grid point, draw): a list of blocks, each a mixed-radix
    product, so any flight is built from its index alone."""

    def __init__(self, spec: Mapping):
        self.spec = spec
        self.blocks: list[tuple] = []  # (start, size, condition, tag, axes)
        self._gens: dict = {}
        n = 0
        if spec["kind"] == "suite":
            n = len(_suite(spec["suite"]))
            self.blocks.append((0, n, spec["suite"], "suite", ()))
        for c in spec["conditions"] if spec["kind"] != "suite" else ():
            if spec["kind"] == "monte_carlo":
                self.blocks.append((n, spec["flights"], c, "mc", ()))
                n += spec["flights"]
                continue
            g = spec["grid"]
            for f in g["failures"]:
                if f == "spring_rupture":
                    axes = (("lane", g["lanes"]), ("onset_s", g["onsets_s"]),
                            ("draw", list(range(g["tolerance_draws"]))))
                else:
                    axes = (("lane", g["lanes"]), ("frequency_hz", g["frequencies_hz"]),
                            ("amplitude", g["amplitudes"][f]), ("waveform", g["waveforms"]),
                            ("onset_s", g["onsets_s"]), ("phase_rad", g["phases_rad"]),
                            ("draw", list(range(g["tolerance_draws"]))))
                size = math.prod(len(v) for _, v in axes)  # Python ints: no overflow for huge grids
                self.blocks.append((n, size, c, f, axes))
                n += size
            if g["healthy_flights"]:
                self.blocks.append((n, g["healthy_flights"], c, "healthy", ()))
                n += g["healthy_flights"]
        self.n = n

    def __len__(self):
        return self.n

    def _gen(self, c):
        if c not in self._gens:
            self._gens[c] = ScenarioGenerator(**self.spec["conditions"][c])
        return self._gens[c]

    def locate(self, i: int) -> tuple[str, str, dict]:
        """(condition, tag, point) of flight ``i``: tag a failure, "healthy" or "mc"."""
        if not 0 <= i < self.n:
            raise IndexError(f"flight {i} outside [0, {self.n})")
        for start, size, c, tag, axes in self.blocks:
            if i < start + size:
                k = i - start
                point = {}
                for name, values in reversed(axes):  # the last axis varies fastest
                    k, r = divmod(k, len(values))
                    point[name] = values[r]
                if not axes:
                    point["draw"] = i - start
                return c, tag, point
        raise AssertionError("unreachable")

    def scenario(self, i: int):
        """(Scenario, condition, draw) of flight ``i``."""
        c, tag, p = self.locate(i)
        seed0 = self.spec["seed"]
        if tag == "suite":
            return _suite(c)[p["draw"]], c, p["draw"]
        if tag == "mc":
            return self._gen(c).sample(derive_seed(seed0, c, "mc", p["draw"])), c, p["draw"]
        if tag == "healthy":
            d = self._gen(c).sample(derive_seed(seed0, c, "healthy", p["draw"])).to_dict()
            d["omf"] = None
            return Scenario.from_dict(d), c, p["draw"]
        d = self._gen(c).sample(derive_seed(seed0, c, "draw", p["draw"])).to_dict()
        if tag == "spring_rupture":
            d["omf"] = {"kind": tag, "lane": p["lane"], "onset_s": p["onset_s"], "frequency_hz": 1.0,
                        "amplitude": 0.0, "waveform": "square", "phase_rad": 0.0}
        else:
            d["omf"] = {"kind": tag, "lane": p["lane"], "onset_s": p["onset_s"], "frequency_hz": p["frequency_hz"],
                        "amplitude": p["amplitude"], "waveform": p["waveform"], "phase_rad": p["phase_rad"]}
        try:
            return Scenario.from_dict(d), c, p["draw"]
        except ValueError as exc:
            raise ValueError(f"flight {i} (condition {c!r}, {tag}, {p}): {exc}") from exc


@functools.lru_cache(maxsize=4)
def _suite(name: str) -> tuple:
    return tuple(suite_scenarios(name))


def scenarios(spec, start: int = 0, stop: int | None = None) -> list:
    """The campaign's scenarios ``start:stop`` (for inspection; the workers build their own)."""
    spec = load_spec(spec) if not (isinstance(spec, Mapping) and "n_flights" in spec) else spec
    lay = _Layout(spec)
    return [lay.scenario(i)[0] for i in range(start, min(stop if stop is not None else lay.n, lay.n))]


def n_shards(spec: Mapping) -> int:
    return -(-spec["n_flights"] // spec["shard_size"])


def run_shard(args) -> list[dict]:
    """Worker: fly shard ``k`` of ``spec``: its records, flight by flight, monitors in spec order
    (the keep reference first), through evaluate.benchmark.flights.fly_scenarios. ``columns`` (the
    campaign's, ``campaign_columns``; default this version's): the healthy twins are flown only for a
    campaign that records ``damaging_by_omf``."""
    spec, k, *rest = args
    columns = tuple(rest[0]) if rest else COLUMN_NAMES
    lay = _Layout(spec)
    env = ElevatorOMFEnv()
    mons = {m["label"]: build_monitor(m) for m in spec["monitors"]}
    out = []
    lo, hi = k * spec["shard_size"], min((k + 1) * spec["shard_size"], spec["n_flights"])
    for i in range(lo, hi):
        sc, cond, draw = lay.scenario(i)
        for r in fly_scenarios(mons, [sc], env=env, twins="damaging_by_omf" in columns):  # one shared flight until a monitor acts
            r.update(flight=i, condition=cond, draw=draw, waveform=None if sc.omf is None else sc.omf.waveform)
            out.append({c: r[c] for c in COLUMN_NAMES})
    return out


# ---------------------------------------------------------------------------------------------- shard files
def _shard_path(out_dir: str, k: int, fmt: str) -> str:
    return os.path.join(out_dir, "shards", f"shard-{k:06d}.{fmt}")


def campaign_columns(man: Mapping) -> tuple:
    """The record columns of the campaign ``man`` (its manifest, or a spec: the current columns)."""
    cols = tuple(man.get("columns") or COLUMN_NAMES)
    if cols != COLUMN_NAMES and cols not in EARLIER_COLUMN_SETS:
        raise ShardError(f"the campaign's columns {list(cols)} are not this version's {list(COLUMN_NAMES)} nor an "
                         f"earlier one: rerun it with --rebuild (its shards are discarded and flown again), or "
                         f"read it with the version that wrote it")
    return cols


def _arrow_schema(columns: tuple = COLUMN_NAMES):
    import pyarrow as pa
    t = {int: pa.int64(), float: pa.float64(), str: pa.string(), bool: pa.bool_()}
    return pa.schema([pa.field(n, t[ty], nullable=nl) for n, ty, nl in COLUMNS if n in columns])


def _require_pyarrow():
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError as exc:
        raise ImportError("format 'parquet' needs pyarrow: install the ray extra: pip install -e '.[ray]' "
                          "(or use format: csv)") from exc


def write_records(path: str, records: list[dict], fmt: str, columns: tuple = COLUMN_NAMES) -> None:
    """Atomically: a temporary file, then a rename (a killed run leaves no half shard); ``columns``:
    the campaign's (``campaign_columns``), the records' other keys left out."""
    tmp = f"{path}.tmp-{os.getpid()}"
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq
        table = pa.Table.from_pylist([{c: r[c] for c in columns} for r in records], schema=_arrow_schema(columns))
        pq.write_table(table, tmp)
    else:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(columns)
            for r in records:
                w.writerow(["" if r[c] is None else repr(r[c]) if isinstance(r[c], float) else r[c]
                            for c in columns])
    os.replace(tmp, path)


class ShardError(ValueError):
    """A shard file that is not what its campaign wrote (empty, truncated, edited)."""


_BAD_SHARD = "delete it and rerun the campaign to recompute it"


def read_records(path: str, columns: tuple = COLUMN_NAMES) -> list[dict]:
    """The records of one shard file of a campaign with ``columns`` (``campaign_columns``), every
    column of this version in each (None where the campaign has none); ShardError for an empty or
    unreadable one, or one with other columns."""
    missing = {c: None for c in COLUMN_NAMES if c not in columns}
    if path.endswith(".parquet"):
        import pyarrow.parquet as pq
        try:
            table = pq.read_table(path)
        except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a damaged file
            raise ShardError(f"{path}: not a readable parquet shard ({exc}): {_BAD_SHARD}") from None
        if tuple(table.column_names) != tuple(columns):
            raise ShardError(f"{path}: unexpected columns {table.column_names}: {_BAD_SHARD}")
        return [{**r, **missing} for r in table.to_pylist()]
    conv = {int: int, float: float, str: str, bool: lambda s: s == "True"}
    out = []
    with open(path, newline="") as fh:
        rd = csv.reader(fh)
        head = next(rd, None)
        if head is None:
            raise ShardError(f"{path}: empty shard file: {_BAD_SHARD}")
        if tuple(head) != tuple(columns):
            raise ShardError(f"{path}: unexpected columns {head}: {_BAD_SHARD}")
        types = [(ty, nl) for n, ty, nl in COLUMNS if n in columns]
        for line, row in enumerate(rd, start=2):
            if len(row) != len(columns):
                raise ShardError(f"{path}: line {line} has {len(row)} of {len(columns)} columns (a truncated "
                                 f"file?): {_BAD_SHARD}")
            try:
                out.append({**{n: (None if (nl and v == "") else conv[ty](v))
                               for n, v, (ty, nl) in zip(columns, row, types)}, **missing})
            except ValueError as exc:
                raise ShardError(f"{path}: line {line}: {exc}: {_BAD_SHARD}") from None
    return out


def read_shard(out_dir: str, k: int, man: Mapping) -> list[dict]:
    """Shard ``k`` of the campaign ``man`` (a manifest or a normalised spec), checked complete: one
    record per flight of the shard and monitor, in flight order; ShardError otherwise."""
    p = _shard_path(out_dir, k, man["format"])
    if not os.path.exists(p):
        raise ShardError(f"{out_dir}: shard {k} is missing: the campaign is not finished (rerun it to resume)")
    recs = read_records(p, campaign_columns(man))
    lo, hi = k * man["shard_size"], min((k + 1) * man["shard_size"], man["n_flights"])
    n_mon = len(man["monitors"])
    want = [i for i in range(lo, hi) for _ in range(n_mon)]
    got = [r["flight"] for r in recs]
    if got != want:
        raise ShardError(f"{p}: {len(recs)} records of flights {sorted(set(got))[:3]}..., expected {len(want)} "
                         f"({hi - lo} flights {lo}..{hi - 1} x {n_mon} monitors): {_BAD_SHARD}")
    return recs


def load_results(out_dir: str) -> list[dict]:
    """Every record of a campaign folder, shard by shard (flight order), each shard checked complete."""
    man = read_manifest(out_dir)
    if man is None:
        raise ValueError(f"{out_dir} holds no campaign (no manifest.json)")
    out = []
    for k in range(man["n_shards"]):
        out += read_shard(out_dir, k, man)
    return out


def read_manifest(out_dir: str) -> dict | None:
    """The campaign manifest of ``out_dir``, None without one; ValueError for a manifest.json that is
    not a campaign's (never overwritten, never deleted)."""
    p = os.path.join(out_dir, "manifest.json")
    if not os.path.exists(p):
        return None
    try:
        with open(p) as fh:
            man = json.load(fh)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p} is not a campaign manifest ({exc}): choose another output folder") from None
    if not isinstance(man, dict) or any(k not in man for k in MANIFEST_KEYS):
        what = type(man).__name__ if not isinstance(man, dict) else f"no {[k for k in MANIFEST_KEYS if k not in man]}"
        raise ValueError(f"{p} is not a campaign manifest ({what}; a campaign's has {list(MANIFEST_KEYS)}): "
                         f"choose another output folder")
    man.setdefault("shard_size", -(-man["n_flights"] // max(man["n_shards"], 1)))
    man.setdefault("monitors", [])
    return man


# ---------------------------------------------------------------------------------------------- summary
def _group_value(o: Mapping, col: str) -> str:
    v = o[col]
    if v is None:
        return "healthy" if col == "kind" else "-"
    return repr(v) if isinstance(v, float) else str(v)


def summarise(out_dir: str, spec: Mapping) -> list[dict]:
    """Benchmark metrics per monitor, overall and per ``summary.group_by`` group, shard by shard."""
    accs: dict[tuple, Tally] = {}
    group_by = spec["summary"]["group_by"]
    stored = read_manifest(out_dir)  # the columns the campaign began with (campaign_columns)
    man = {**spec, "monitors": [m["label"] for m in spec["monitors"]],
           "columns": stored["columns"] if stored else list(COLUMN_NAMES)}
    for k in range(n_shards(spec)):
        for o in read_shard(out_dir, k, man):
            for gb in group_by:
                key = (o["monitor"], ",".join(gb), ",".join(_group_value(o, c) for c in gb) if gb else "all")
                a = accs.get(key)
                if a is None:
                    a = accs[key] = Tally()
                a.add(o)
    labels = [m["label"] for m in spec["monitors"]]
    gbs = [",".join(gb) for gb in group_by]
    rows = [{"monitor": m, "group_by": gb or "all", "group": g, **a.row()} for (m, gb, g), a in accs.items()]
    rows.sort(key=lambda r: (gbs.index("" if r["group_by"] == "all" else r["group_by"]), labels.index(r["monitor"])))
    return rows


SUMMARY_FILES = ("summary.json", "summary.csv", "summary.parquet")


def write_summary(out_dir: str, spec: Mapping, rows: list[dict], extra: Mapping) -> list[str]:
    """summary.json (strict: NaN as null), summary.csv (and summary.parquet), each written atomically."""
    files = [atomic_write_json(os.path.join(out_dir, "summary.json"), {
        "campaign": spec["name"], "spec_hash": spec_hash(spec), "n_flights": spec["n_flights"],
        "monitors": [m["label"] for m in spec["monitors"]], **extra, "rows": rows}, indent=1)]
    files.append(atomic_write_csv(os.path.join(out_dir, "summary.csv"), rows))
    if spec["format"] == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq
        p = os.path.join(out_dir, "summary.parquet")
        tmp = f"{p}.tmp-{os.getpid()}"
        pq.write_table(pa.Table.from_pylist(rows), tmp)
        os.replace(tmp, p)
        files.append(p)
    return files


def format_summary(rows: list[dict], group_by: str = "all") -> str:
    head = (f"{'monitor':<16} {'group':<22} {'flights':>7} {'score':>6} {'damaging':>11} {'all OMF':>11} "
            f"{'false/h':>8} {'wrong':>5} {'lat per':>7} {'budget max':>10}")
    lines = [head, "-" * len(head)]
    for r in rows:
        if r["group_by"] != group_by:
            continue
        lines.append(f"{r['monitor']:<16} {r['group'][:22]:<22} {r['n_flights']:>7} {r['score']:6.3f} "
                     f"{r['damaging_detected']:>5}/{r['damaging_total']:<5} {r['omf_detected']:>5}/{r['omf_total']:<5} "
                     f"{r['false_passivations_per_flight_hour']:8.2f} {r['wrong_lane']:>5} "
                     f"{r['latency_periods_median']:7.2f} {r['budget_used_max']:10.3f}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- driver
def _git_commit() -> str | None:
    try:
        import subprocess
        here = os.path.dirname(os.path.abspath(__file__))
        return subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=5).stdout.strip() or None
    except Exception:  # noqa: BLE001 - informational only
        return None


def prepare(out_dir: str, spec: Mapping, rebuild: bool = False) -> dict:
    """Create or check ``out_dir``: a manifest of another spec is refused (or, with ``rebuild``,
    its shards and summary are discarded)."""
    h = spec_hash(spec)
    man = read_manifest(out_dir)
    shard_dir = os.path.join(out_dir, "shards")
    stale = man is not None and man.get("spec_hash") != h
    if rebuild and man is not None and tuple(man.get("columns") or ()) != COLUMN_NAMES:
        stale = True  # a rebuild also brings a campaign begun with other columns to this version's
    orphan = man is None and os.path.isdir(shard_dir) and any(SHARD_FILE.match(f) for f in os.listdir(shard_dir))
    if (stale or orphan) and not rebuild:
        what = (f"campaign {man.get('name')!r} with spec hash {man.get('spec_hash')}" if stale
                else "shards without a manifest.json")
        raise ValueError(f"{out_dir} holds {what}, but this spec ({spec['name']!r}) hashes to {h}: its shards are "
                         f"not this campaign's. Pass rebuild=True (--rebuild) to discard them, or choose another "
                         f"output folder")
    if stale or orphan:  # delete only what a campaign wrote: its shards, their temporaries, its summary
        for f in os.listdir(shard_dir) if os.path.isdir(shard_dir) else []:
            if SHARD_FILE.match(f) or SHARD_TMP_FILE.match(f):
                os.remove(os.path.join(shard_dir, f))
        if stale:
            for f in SUMMARY_FILES:
                if os.path.isfile(os.path.join(out_dir, f)):
                    os.remove(os.path.join(out_dir, f))
        man = None
    os.makedirs(shard_dir, exist_ok=True)
    for f in os.listdir(shard_dir):  # half-written files of a killed run (one driver per folder)
        if SHARD_TMP_FILE.match(f):
            os.remove(os.path.join(shard_dir, f))
    if man is None:
        from importlib import metadata
        try:
            version = metadata.version("hydro-omf")
        except metadata.PackageNotFoundError:
            version = None
        man = {"name": spec["name"], "spec_hash": h, "n_flights": spec["n_flights"], "n_shards": n_shards(spec),
               "shard_size": spec["shard_size"], "format": spec["format"],
               "monitors": [m["label"] for m in spec["monitors"]], "columns": list(COLUMN_NAMES),
               "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "hydro_omf_version": version,
               "git_commit": _git_commit(),
               "spec": {k: v for k, v in _plain(spec).items() if k != "execution"}}
        atomic_write_json(os.path.join(out_dir, "manifest.json"), man, indent=1)
    return man


def run_campaign(spec, out_dir: str, backend: str | None = None, jobs: int | None = None,
                 address: str | None = None, runtime_env: dict | None = None, max_shards: int | None = None,
                 rebuild: bool = False, progress: bool = False) -> dict:
    """Run (or resume) a campaign into ``out_dir``; ``backend``/``jobs``/``address``/``runtime_env``
    default to the spec's ``execution``. ``max_shards``: compute at most that many missing shards
    and stop (a partial run; the next call resumes). Returns what was done: ``computed`` and
    ``skipped`` shard indices, ``complete``, ``flights_per_s`` of the computed shards, the summary
    ``files`` and ``rows`` once complete."""
    spec = load_spec(spec) if not (isinstance(spec, Mapping) and "n_flights" in spec) else dict(spec)
    ex = spec["execution"]
    backend = check_backend(backend or ex["backend"])
    jobs = jobs if jobs is not None else ex["jobs"]
    address = address if address is not None else ex["address"]
    runtime_env = runtime_env if runtime_env is not None else ex["runtime_env"]
    if max_shards is not None:
        max_shards = integer("max_shards", max_shards, 0, MAX_CAMPAIGN_FLIGHTS)
    if spec["format"] == "parquet":
        _require_pyarrow()
    check_output_dir(out_dir, "campaign output folder (--out)")
    man = prepare(out_dir, spec, rebuild)
    columns = campaign_columns(man)  # a campaign resumed keeps the columns it began with
    total = man["n_shards"]
    present = set(os.listdir(os.path.join(out_dir, "shards")))
    done = [k for k in range(total) if os.path.basename(_shard_path(out_dir, k, spec["format"])) in present]
    todo = sorted(set(range(total)) - set(done))
    if max_shards is not None:
        todo = todo[:max_shards]
    computed: list[int] = []
    t_start = t0 = time.perf_counter()
    n_fl = 0
    if todo:
        kw = {"runtime_env": runtime_env} if backend == "ray" else {}
        with get_backend(backend, jobs, address, **kw) as be:
            workers = be.workers
            t0 = time.perf_counter()  # flights/s from here: Ray's start-up is reported apart
            for j, (i, recs) in enumerate(be.imap(run_shard, [(spec, k, columns) for k in todo])):
                k = todo[i]
                write_records(_shard_path(out_dir, k, spec["format"]), recs, spec["format"], columns)
                computed.append(k)
                n_fl += len(recs) // len(spec["monitors"])
                if progress:
                    el = time.perf_counter() - t0
                    sys.stderr.write(f"\rcampaign {spec['name']}: {len(done) + j + 1}/{total} shards, "
                                     f"{n_fl / el:6.1f} flights/s, {el:6.0f} s")
                    sys.stderr.flush()
        if progress:
            sys.stderr.write("\n")
    else:
        workers = 0
    wall = time.perf_counter() - t0
    startup = t0 - t_start
    complete = len(done) + len(computed) == total
    out = {"out_dir": out_dir, "spec_hash": man["spec_hash"], "n_flights": spec["n_flights"], "n_shards": total,
           "skipped": done, "computed": sorted(computed), "complete": complete, "backend": backend,
           "workers": workers, "startup_s": startup, "wall_s": wall, "flights_computed": n_fl,
           "flights_per_s": n_fl / wall if n_fl else math.nan, "files": [], "rows": []}
    if complete:
        rows = summarise(out_dir, spec)
        out["rows"] = rows
        out["files"] = write_summary(out_dir, spec, rows, {"shards": total})
    return out


def main(spec_path: str, out_dir: str | None = None, backend: str | None = None, jobs: int | None = None,
         address: str | None = None, max_shards: int | None = None, rebuild: bool = False,
         runtime_env: dict | None = None, dry_run: bool = False) -> int:
    spec = load_spec(spec_path, build_monitors=not dry_run)
    out_dir = out_dir or os.path.join("results", spec["name"])
    mons = [m["label"] for m in spec["monitors"]]
    print(f"campaign {spec['name']!r} ({spec['kind']}): {spec['n_flights']} flights x {len(mons)} monitors "
          f"({', '.join(mons)}) in {n_shards(spec)} shards of {spec['shard_size']}, spec hash {spec_hash(spec)} "
          f"-> {out_dir}")
    if dry_run:
        print("dry run: the spec is valid; monitors checked by name only (no module:Class imported, no policy "
              "file loaded)")
        return 0
    res = run_campaign(spec, out_dir, backend, jobs, address, runtime_env, max_shards, rebuild,
                       progress=sys.stderr.isatty())
    print(f"{len(res['skipped'])} shards already there, {len(res['computed'])} computed on {res['backend']} "
          f"({res['workers']} workers) in {res['wall_s']:.1f} s (+ {res['startup_s']:.1f} s start-up)"
          + (f": {res['flights_per_s']:.2f} flights/s" if res["flights_computed"] else ""))
    if not res["complete"]:
        left = res["n_shards"] - len(res["skipped"]) - len(res["computed"])
        print(f"{left} shards left: rerun the same command to resume")
        return 0
    print(format_summary(res["rows"]))
    print("wrote " + ", ".join(res["files"]))
    return 0
