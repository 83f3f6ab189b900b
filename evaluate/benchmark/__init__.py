"""How good is a monitor: fixed suites, flying monitors on them, scoring the outcomes.

* ``suites.py``: the fixed scenario suites (smoke, dev, test, large, stress_dev, stress, sweep) and
  their hash; ``stress.py``: the envelope families behind the stress suites.
* ``flights.py``: ``fly`` / ``fly_all`` / ``fly_scenarios`` / ``fly_suite``, the one path from
  scenarios and monitors to outcome records (hydro_env.outcome), with the keep reference.
* ``scoring.py``: ``Tally`` / ``leaderboard_row``, the one definition of a leaderboard row.
* ``tuning.py``: threshold sweeps and replays of the built-in monitors on ``dev``.
* ``datasets.py``: flights recorded into Minari datasets; ``plots.py``: figures; ``cli.py``:
  ``python -m evaluate benchmark``.

Monitors are named by spec through monitors.registry.
"""
