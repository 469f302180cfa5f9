"""Does a policy's exploration ever carry the valve past where the policy stops? Figures of
``vacm diagnose --explore NOISE`` JSONs beside the policy's deterministic episode.

    python -m vacm_analysis exploration --out PREFIX FILE.json ...
        [--margin 1.0]

Each FILE is one ``vacm diagnose`` JSON: either a policy's deterministic episode (no
``--explore``) or N episodes of the same policy played with an exploration noise
(``--explore white``, ``ar1=RHO``, ``color=BETA``; ``--explore-scale K`` widens it).
Files are grouped by the weights they diagnosed (the JSON's ``run``, and each checkpoint
copy's env steps for ``vacm diagnose --snapshots``); each group needs a deterministic
episode, whose furthest valve angle is the policy's *stop* (its final angle can lie lower:
a policy that lets go near the end lets the valve turn back).

An explored episode *passes the stop* when its valve goes more than ``--margin`` rad
(default 1.0) beyond that stop at any step. On the valve task the kept stalled, plateaued
and learned SAC policies stop at furthest angles 1.3-1.4 rad apart, and going on past a
stop takes a re-grasp (docs/experiments.md), so the share of explored episodes that pass
is how often training's own noise puts such a re-grasp into the replay for the critic to
learn from. It is reported per policy and noise with a Wilson 95% interval.

Writes ``PREFIX.png`` (per policy, each explored episode's furthest valve angle by noise,
the stop and the stop plus the margin drawn across) and ``PREFIX.csv`` (a row per explored
episode: ``policy``, ``noise``, ``label``, ``success``, ``valve_end``, ``valve_max``,
``stop``, ``passed``), and ``PREFIX-angles.csv``, every episode's valve angle after each
step (the deterministic ones too: ``policy``, ``noise``, ``label``, ``angle_0``, ...), so
that another margin or measure can be tried without the JSONs; prints the rates.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from vacm_analysis.diagnosis import _info, _pyplot, number
from vacm_analysis.tables import wilson, write_csv

# Beyond the stop by more than this (rad) counts as passing it: most of the way to the next
# stop (the kept policies' stops lie 1.3-1.4 rad apart).
PASS_MARGIN = 1.0


def noise_name(explore: str | None, scale: float | None = None) -> str:
    """The JSON's ``explore`` (the learner's ``NoiseKind`` as Rust's Debug prints it) as a
    short name: ``deterministic``, ``white``, ``AR(1) 0.8``, ``1/f^1`` (pink); with its
    ``explore_scale`` other than 1, `` x2`` and so on after it."""
    if not explore:
        return "deterministic"
    if scale is not None and scale != 1:
        return f"{noise_name(explore)} x{scale:g}"
    ar1 = re.fullmatch(r"Ar1 \{ rho: ([0-9.eE+-]+) \}", explore)
    if ar1:
        rho = float(ar1.group(1))
        return "white" if rho == 0 else f"AR(1) {rho:g}"
    colored = re.fullmatch(r"Colored \{ beta: ([0-9.eE+-]+), horizon: \d+ \}", explore)
    if colored:
        return f"1/f^{float(colored.group(1)):g}"
    return explore


def noise_order(name: str) -> tuple[float, int, str]:
    """Noises by width (``xK``), then white, AR(1), coloured: the figure's order."""
    base, _, scale = name.partition(" x")
    family = next((i for i, p in enumerate(("white", "AR(1)", "1/f^")) if base.startswith(p)), 3)
    return (float(scale or 1), family, base)


def policy_name(document: dict, entry: dict) -> str:
    """A short name for the diagnosed weights: the run folder's name and the weights'
    label (``best``, ``last``), or ``@STEPS`` for a checkpoint copy (``vacm diagnose
    --snapshots``)."""
    name = Path(str(document.get("run", "?"))).name
    weights = str(entry["label"]).split("#")[0]
    return f"{name}@{weights}" if entry.get("env_steps") is not None else f"{name} {weights}"


def played_under(document: dict) -> tuple:
    """What the episodes were played in: the run, the scenario and the worker's options."""
    return (
        str(document.get("run")),
        document.get("scenario", "base"),
        tuple(document.get("env_options") or ()),
    )


def valve_angles(entry: dict) -> np.ndarray:
    return np.array([_info(step, "valve_angle") for step in entry.get("steps", [])])


def read_documents(paths: list[Path]) -> dict[str, dict[str, list[dict]]]:
    """policy -> noise -> its episodes (diagnoses), refusing a file without angles or a
    policy and noise that two files give."""
    grouped: dict[str, dict[str, list[dict]]] = {}
    source: dict[tuple[str, str], int] = {}
    setting: dict[str, tuple] = {}
    for index, path in enumerate(paths):
        if not Path(path).is_file():
            raise ValueError(f"{path} is not a file")
        document = json.loads(Path(path).read_text())
        entries = document.get("diagnoses") or []
        if not entries:
            raise ValueError(f"{path} holds no diagnoses")
        if any(np.isnan(valve_angles(e)).all() for e in entries):
            raise ValueError(f"{path}: an episode without valve angles (not the valve env?)")
        noise = noise_name(document.get("explore"), document.get("explore_scale"))
        for entry in entries:
            policy = policy_name(document, entry)
            if source.setdefault((policy, noise), index) != index:
                raise ValueError(f"{path}: {policy} played with {noise} comes twice")
            # One name, one set of weights played in one setting: two runs of one folder
            # name, or a scenario or env options other than the stop's, would mix.
            if setting.setdefault(policy, played_under(document)) != played_under(document):
                raise ValueError(
                    f"{path}: {policy} comes from another run, scenario or env options "
                    f"than before: {played_under(document)} against {setting[policy]}"
                )
            grouped.setdefault(policy, {}).setdefault(noise, []).append(entry)
    for policy, by_noise in grouped.items():
        if "deterministic" not in by_noise:
            raise ValueError(f"{policy}: no deterministic episode (diagnose without --explore)")
        if len(by_noise["deterministic"]) > 1:
            raise ValueError(
                f"{policy}: {len(by_noise['deterministic'])} deterministic episodes; the stop "
                "is one episode's (the base scene's reset is deterministic: give one)"
            )
        if len(by_noise) < 2:
            raise ValueError(f"{policy}: no explored episodes (vacm diagnose --explore NOISE)")
    return grouped


def episode_rows(grouped: dict[str, dict[str, list[dict]]], margin: float) -> list[dict]:
    rows = []
    for policy, by_noise in grouped.items():
        stop = float(np.nanmax(valve_angles(by_noise["deterministic"][0])))
        for noise, entries in by_noise.items():
            if noise == "deterministic":
                continue
            for entry in entries:
                valve = valve_angles(entry)
                furthest = float(np.nanmax(valve))
                rows.append(
                    {
                        "policy": policy,
                        "noise": noise,
                        "label": entry["label"],
                        "success": number(entry.get("success")),
                        "valve_end": float(valve[-1]),
                        "valve_max": furthest,
                        "stop": stop,
                        "passed": furthest > stop + margin,
                    }
                )
    return rows


def angle_rows(grouped: dict[str, dict[str, list[dict]]]) -> list[dict]:
    """Every episode's valve angles, a row each (to 4 decimals: 0.1 mrad)."""
    rows = []
    for policy, by_noise in grouped.items():
        for noise, entries in by_noise.items():
            for entry in entries:
                angles = {
                    f"angle_{t}": round(float(a), 4) for t, a in enumerate(valve_angles(entry))
                }
                rows.append({"policy": policy, "noise": noise, "label": entry["label"], **angles})
    return rows


def rates(rows: list[dict]) -> list[dict]:
    """Per policy and noise: episodes, how many passed the stop (Wilson 95%), mean success."""
    out = []
    for key in dict.fromkeys((r["policy"], r["noise"]) for r in rows):
        mine = [r for r in rows if (r["policy"], r["noise"]) == key]
        k, n = sum(r["passed"] for r in mine), len(mine)
        low, high = wilson(k, n)
        out.append(
            {
                "policy": key[0],
                "noise": key[1],
                "episodes": n,
                "passed": k,
                "wilson95": (round(low, 3), round(high, 3)),
                "success_mean": float(np.mean([r["success"] for r in mine])),
                "stop": mine[0]["stop"],
            }
        )
    return out


def figure(rows: list[dict], summary: list[dict], out: Path, margin: float) -> None:
    plt = _pyplot()
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    columns = min(3, len(policies))
    lines = -(-len(policies) // columns)
    fig, panels = plt.subplots(
        lines, columns, figsize=(3.8 * columns, 3.3 * lines), dpi=120, squeeze=False
    )
    rng = np.random.default_rng(0)  # the strip's horizontal jitter only
    for panel, policy in zip(panels.flat, policies, strict=False):
        mine = [r for r in rows if r["policy"] == policy]
        noises = sorted(dict.fromkeys(r["noise"] for r in mine), key=noise_order)
        stop = mine[0]["stop"]
        for i, noise in enumerate(noises):
            furthest = np.array([r["valve_max"] for r in mine if r["noise"] == noise])
            x = i + rng.uniform(-0.18, 0.18, furthest.size)
            panel.scatter(x, furthest, s=10, alpha=0.7)
            rate = next(s for s in summary if (s["policy"], s["noise"]) == (policy, noise))
            panel.annotate(
                f"{rate['passed']}/{rate['episodes']}",
                (i, 1.0),
                xycoords=("data", "axes fraction"),
                ha="center",
                va="top",
                fontsize=7,
            )
        panel.axhline(stop, color="black", lw=0.9, label="deterministic stop")
        panel.axhline(stop + margin, color="grey", lw=0.9, ls="--", label=f"stop + {margin:g}")
        panel.set_xticks(range(len(noises)), noises, fontsize=7, rotation=35, ha="right")
        panel.set_title(policy, fontsize=8)
        panel.tick_params(labelsize=7)
        panel.grid(alpha=0.3, axis="y")
    for panel in list(panels.flat)[len(policies) :]:
        panel.axis("off")
    for panel in panels[:, 0]:
        panel.set_ylabel("furthest valve angle (rad)", fontsize=8)
    panels.flat[0].legend(fontsize=6, loc="lower right")
    fig.suptitle(
        "Explored episodes: how far the valve went (episodes past stop + margin / all)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def exploration(paths: list[Path], out: Path, margin: float = PASS_MARGIN) -> list[dict]:
    """Writes OUT's figure and CSV; returns the rates (``rates``)."""
    if margin <= 0:
        raise ValueError("--margin must be positive")
    grouped = read_documents(paths)
    rows = episode_rows(grouped, margin)
    summary = rates(rows)
    png = out if out.suffix == ".png" else out.with_name(out.name + ".png")
    png.parent.mkdir(parents=True, exist_ok=True)
    figure(rows, summary, png, margin)
    write_csv(png.with_suffix(".csv"), rows)
    angles = angle_rows(grouped)
    columns = max((list(r) for r in angles), key=len)
    write_csv(png.with_name(png.stem + "-angles.csv"), angles, columns)
    for s in summary:
        low, high = s["wilson95"]
        print(
            f"{s['policy']:>16} {s['noise']:>10}: past the stop ({s['stop']:.2f} + {margin:g} rad)"
            f" in {s['passed']}/{s['episodes']} [{low:.2f}, {high:.2f}],"
            f" success {s['success_mean']:.3f}"
        )
    print(f"wrote {png} and {png.with_suffix('.csv')}")
    return summary


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "exploration",
        help="how often `vacm diagnose --explore` episodes pass the policy's deterministic stop",
    )
    parser.add_argument("files", nargs="+", type=Path, metavar="FILE.json")
    parser.add_argument("--out", type=Path, required=True, metavar="PREFIX")
    parser.add_argument(
        "--margin", type=float, default=PASS_MARGIN, metavar="RAD", help="beyond the stop by"
    )
    parser.set_defaults(handler=lambda args: exploration(args.files, args.out, args.margin))
