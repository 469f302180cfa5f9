"""``python -m vacm_analysis COMMAND ...``: ``curves`` (:mod:`vacm_analysis.curves`) and
``table1`` (:mod:`vacm_analysis.table1`)."""

from vacm_analysis.curves import main

main()
