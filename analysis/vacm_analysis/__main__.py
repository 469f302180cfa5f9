"""``python -m vacm_analysis COMMAND ...``: ``curves`` (:mod:`vacm_analysis.curves`),
``table1`` (:mod:`vacm_analysis.table1`), ``report`` (:mod:`vacm_analysis.report`) and
``diagnosis`` (:mod:`vacm_analysis.diagnosis`), wired in :mod:`vacm_analysis.cli`."""

from vacm_analysis.cli import main

main()
