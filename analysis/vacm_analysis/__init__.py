"""VACM's analysis side: figures and tables from the learner's run folders.

The learner writes ``metrics.jsonl``, ``summary.json`` and ``best/`` per run; everything
here reads those files only, so it needs neither MuJoCo nor libtorch.
"""
