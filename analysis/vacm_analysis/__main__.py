"""``python -m vacm_analysis COMMAND ...``: ``curves`` (:mod:`vacm_analysis.curves`),
``table1`` (:mod:`vacm_analysis.table1`) and ``report`` (:mod:`vacm_analysis.report`),
wired in :mod:`vacm_analysis.cli`."""

from vacm_analysis.cli import main

main()
