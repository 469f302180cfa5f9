"""``python -m vacm_analysis COMMAND ...``; see :mod:`vacm_analysis.curves`."""

from vacm_analysis.curves import main

main()
