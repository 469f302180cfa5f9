"""``python -m vacm_analysis COMMAND ...``: ``curves`` (:mod:`vacm_analysis.curves`),
``table1`` (:mod:`vacm_analysis.table1`) and ``report`` (:mod:`vacm_analysis.report`)."""

from vacm_analysis.curves import main

main()
