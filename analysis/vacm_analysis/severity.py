"""Which member of a visual-change family costs a policy its score.

    python -m vacm_analysis severity RUN/base.json RUN/MEMBER.json ... --out severity.png

Reads ``scripts/severity.sh``'s results: per run folder, ``base.json`` (the policy's base
score) and one ``vacm eval`` result per family member, named FAMILY-MEMBER as
``python -m envserver.ablations`` lists them (``env_dynamics-light-intensity``): the family's
scenario with that member on and every other at identity. ``FAMILY-none`` (all at identity)
draws the base scene frame for frame, so it must score the base score: the control.
``FAMILY-all`` is the family as Table I draws it.

A member's drop is the run's base score minus its mean over the member's episodes. Per
member over the runs: the mean drop, its range, and how many runs lose more than 0.05;
per family, the sum of the single members' mean drops beside the whole family's (where
the sum is the larger, the members overlap; where smaller, they compound). Members that
exclude each other in the family (the marker's modes: one per episode) each count in full in
that sum, so for object change it overstates what independent members would add up to.

Writes the figure (a panel per family: each member's drop, one dot a run, a bar the mean),
the rows as CSV beside it and the summary as JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vacm_analysis.tables import read_evaluation, write_csv

FAMILIES = ("env_dynamics", "object_change")
FAMILY_TITLES = {"env_dynamics": "Environmental dynamics", "object_change": "Object change"}
LOSS_BAR = 0.05  # a drop larger than this counts as a loss


def parse_member(path: Path) -> tuple[str, str]:
    """(family, member) from a result's file name; ("base", "base") for base.json."""
    stem = Path(path).stem
    if stem == "base":
        return "base", "base"
    for family in FAMILIES:
        if stem.startswith(family + "-"):
            return family, stem[len(family) + 1 :].replace("-", " ")
    raise ValueError(f"{path}: not base.json nor FAMILY-MEMBER.json with FAMILY in {FAMILIES}")


def read_result(path: Path) -> dict:
    """One result: its run (the folder it lies in), model, family, member and score."""
    path = Path(path)
    family, member = parse_member(path)
    summary, result = read_evaluation(path, "base" if family == "base" else family)
    return {
        "run": path.parent.name,
        "model": summary.get("model", ""),
        "family": family,
        "member": member,
        "episodes": int(result["episodes"]),
        "mean": float(result["success_mean"]),
        "std": float(result["success_std"]),
    }


def severity_rows(results: list[dict]) -> list[dict]:
    """One row per run and member with its drop from the run's base score."""
    base = {r["run"]: r["mean"] for r in results if r["family"] == "base"}
    rows = []
    for r in results:
        if r["family"] == "base":
            continue
        if r["run"] not in base:
            raise ValueError(f"run {r['run']}: no base.json among the results")
        rows.append(
            {
                **{k: r[k] for k in ("run", "model", "family", "member", "episodes")},
                "base": round(base[r["run"]], 4),
                "mean": round(r["mean"], 4),
                "std": round(r["std"], 4),
                "drop": round(base[r["run"]] - r["mean"], 4),
            }
        )
    return rows


def summarise(rows: list[dict]) -> dict:
    """Per family and member over the runs; per family, the members' sum against "all"."""
    out: dict = {}
    for family in FAMILIES:
        these = [r for r in rows if r["family"] == family]
        if not these:
            continue
        members = {}
        # The control first and the whole family last, the members between as given.
        order = list(dict.fromkeys(r["member"] for r in these))
        order.sort(key=lambda m: {"none": 0, "all": 2}.get(m, 1))
        for member in order:
            drops = np.array([r["drop"] for r in these if r["member"] == member])
            members[member] = {
                "runs": len(drops),
                "mean_drop": round(float(drops.mean()), 4),
                "min_drop": round(float(drops.min()), 4),
                "max_drop": round(float(drops.max()), 4),
                f"runs_losing_over_{LOSS_BAR}": int((drops > LOSS_BAR).sum()),
            }
        singles = [m for m in members if m not in ("none", "all")]
        entry: dict = {"members": members}
        if singles:
            entry["sum_of_single_drops"] = round(sum(members[m]["mean_drop"] for m in singles), 4)
            entry["largest_single"] = max(singles, key=lambda m: members[m]["mean_drop"])
        if "all" in members:
            entry["all_drop"] = members["all"]["mean_drop"]
        if "none" in members:
            entry["control_max_abs_drop"] = round(
                max(abs(r["drop"]) for r in these if r["member"] == "none"), 4
            )
        out[family] = entry
    return out


def severity(paths: list[Path], out: Path) -> dict:
    """Reads the results, writes OUT (PNG), OUT.csv and OUT.json; returns the summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = severity_rows([read_result(p) for p in paths])
    if not rows:
        raise ValueError("no member results among the files (only base.json)")
    summary = summarise(rows)
    out = Path(out)
    write_csv(out.with_suffix(".csv"), rows)
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2))

    families = [f for f in FAMILIES if f in summary]
    models = list(dict.fromkeys(r["model"] for r in rows))
    colours = dict(zip(models, plt.get_cmap("tab10")(np.arange(len(models))), strict=True))
    heights = [len(summary[f]["members"]) for f in families]
    fig, axes = plt.subplots(
        len(families),
        1,
        figsize=(8, 0.42 * sum(heights) + 1.8 * len(families)),
        gridspec_kw={"height_ratios": heights},
        squeeze=False,
    )
    for ax, family in zip(axes[:, 0], families, strict=True):
        members = list(summary[family]["members"])
        for y, member in enumerate(members):
            ax.barh(y, summary[family]["members"][member]["mean_drop"], color="0.85", zorder=1)
            runs = [r for r in rows if r["family"] == family and r["member"] == member]
            for i, r in enumerate(runs):
                offset = (i - (len(runs) - 1) / 2) * 0.12
                ax.plot(r["drop"], y + offset, "o", ms=4.5, color=colours[r["model"]], zorder=2)
        ax.axvline(0, color="k", lw=0.8)
        ax.axvline(LOSS_BAR, color="grey", ls=":", lw=0.8)
        ax.set_yticks(range(len(members)), members)
        ax.invert_yaxis()
        ax.set_title(f"{FAMILY_TITLES[family]}: one member on, the rest at identity", fontsize=10)
        ax.set_xlabel("drop from the run's base score (base - member's mean)")
    handles = [
        plt.Line2D([], [], color=colours[m], marker="o", ls="", label=m or "?") for m in models
    ]
    axes[0, 0].legend(handles=handles, fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return summary


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "severity",
        help="each visual-change member's cost to a policy's score (scripts/severity.sh)",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("results", nargs="+", type=Path, help="base.json and FAMILY-MEMBER.json")
    parser.add_argument("--out", type=Path, required=True, help="the figure (PNG)")

    def handle(args) -> None:
        summary = severity(args.results, args.out)
        print(json.dumps(summary, indent=2))
        print(f"written to {args.out}")

    parser.set_defaults(handler=handle)
