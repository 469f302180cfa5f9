"""``python -m vacm_analysis COMMAND ...``: ``curves`` and ``gaps`` (:mod:`vacm_analysis.curves`),
``table1`` (:mod:`vacm_analysis.table1`), ``report`` (:mod:`vacm_analysis.report`),
``diagnosis`` (:mod:`vacm_analysis.diagnosis`), ``calibration``
(:mod:`vacm_analysis.calibration`), ``saliency-parts``
(:mod:`vacm_analysis.saliency_parts`), ``milestones`` (:mod:`vacm_analysis.milestones`),
``score-noise`` (:mod:`vacm_analysis.score_noise`), ``snapshot-scores``
(:mod:`vacm_analysis.snapshot_scores`), ``severity`` (:mod:`vacm_analysis.severity`),
``budget-rules`` and ``screening-row`` (:mod:`vacm_analysis.budget_rules`), ``confirmation``
(:mod:`vacm_analysis.confirmation`) and ``exploration`` (:mod:`vacm_analysis.exploration`).
A run's policy is chosen by the learner (``vacm select``), not here.

Each module declares its own subcommand (``add_parser``); only this one gathers them, so
that none of them imports another's command line.
"""

from __future__ import annotations

import argparse

from vacm_analysis import (
    budget_rules,
    calibration,
    confirmation,
    curves,
    diagnosis,
    exploration,
    milestones,
    report,
    saliency_parts,
    score_noise,
    severity,
    snapshot_scores,
    table1,
)


def main(argv: list[str] | None = None) -> None:
    """``python -m vacm_analysis``: every command of the package."""
    # The description the command has always shown: the first line of curves' docstring.
    parser = argparse.ArgumentParser(
        prog="python -m vacm_analysis", description=curves.__doc__.split("\n\n")[0]
    )
    commands = parser.add_subparsers(dest="command", required=True)
    curves.add_parser(commands)
    table1.add_parser(commands)
    report.add_parser(commands)
    diagnosis.add_parser(commands)
    calibration.add_parser(commands)
    saliency_parts.add_parser(commands)
    milestones.add_parser(commands)
    score_noise.add_parser(commands)
    snapshot_scores.add_parser(commands)
    severity.add_parser(commands)
    budget_rules.add_parser(commands)
    confirmation.add_parser(commands)
    exploration.add_parser(commands)
    args = parser.parse_args(argv)
    try:
        args.handler(args)
    except ValueError as error:
        parser.error(str(error))
