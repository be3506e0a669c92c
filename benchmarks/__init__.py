"""The acoplan benchmark harness: ``python -m benchmarks.run SCENARIO...``.

Modules
-------
common   planner lists, the paper's published figures, seed derivation, run
         keys, JSON helpers and the independent path check used for every run
store    the durable run log (``runs.jsonl``), ``results.json`` and the
         OMPL-schema SQLite database ``results.db``
run      the command line, the task graph (raw -> spline -> refined) and the
         worker processes
report   the tables of ``summary.md``
figures  the PNG figures
"""
