"""The report page: built from a small fake reproduction, then opened in headless Chromium
(Debian's ``chromium``, which ``scripts/setup.sh`` installs) to check that every picture
and table loads and that the page's numbers are the CSV's."""

import csv
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from test_table1 import REPS, fake_run  # noqa: E402

from vacm_analysis import report, table1  # noqa: E402


def picture(path, frames=1):
    """A small PNG (or, with frames, an animated GIF) like the saliency tool writes."""
    if path.suffix == ".gif":
        from PIL import Image

        images = [Image.new("RGB", (16, 8), (40 * i, 0, 0)) for i in range(frames)]
        images[0].save(path, save_all=True, append_images=images[1:], duration=100)
    else:
        plt.imsave(path, np.random.default_rng(0).random((8, 16, 3)))


@pytest.fixture
def reproduction(tmp_path):
    runs = tmp_path / "results" / "runs"
    made = []
    for seed in range(3):
        made.append(fake_run(runs, "sac", seed, 0.98, 0.70 + 0.02 * seed, 0.60 + 0.01 * seed))
        made.append(fake_run(runs, "vacm", seed, 0.97, 0.85 + 0.02 * seed, 0.84 - 0.01 * seed))
    for run in made:
        with open(run / "metrics.jsonl", "w") as out:
            for i in range(3):
                record = {"kind": "eval", "env_steps": 5000 * (i + 1), "success_mean": 0.3 * i}
                out.write(json.dumps(record | {"time": 100.0 * i}) + "\n")
    results = tmp_path / "results" / "table1"
    table1.table1(made, results, reps=REPS)
    saliency = tmp_path / "results" / "saliency"
    saliency.mkdir()
    stem = saliency / "saliency-base-seed7"
    picture(stem.with_suffix(".png"))
    picture(stem.with_suffix(".gif"), frames=3)
    stem.with_suffix(".json").write_text(
        json.dumps(
            {
                "scenario": "base",
                "episode_seed": 7,
                "strip_steps": [0, 40, 79],
                "runs": [
                    {"model": "sac", "kind": "perturbation"},
                    {"model": "vacm", "kind": "spatial_attention"},
                ],
            }
        )
    )
    # What vacm_analysis saliency-parts writes (its own test checks the numbers).
    (saliency / "parts").mkdir()
    picture(saliency / "parts" / "parts.png")
    cells = [
        {"model": m, "scenario": "object_change", "part": part, "runs": 3, "episodes": 15}
        | {"mass": mass, "mass_ci_low": low, "mass_ci_high": high, "area": area}
        for m, part, mass, low, high, area in (
            ("sac", "marker", 0.106, 0.05, 0.16, 0.023),
            ("sac", "claw_base", 0.0, None, None, 0.0),
            ("vacm", "marker", 0.016, None, None, 0.023),
        )
    ]
    (saliency / "parts" / "parts.json").write_text(
        json.dumps({"parts": ["claw_base", "marker"], "cells": cells})
    )
    out = tmp_path / "report"
    index = report.report(results, out, runs, saliency)
    return index, results


class Page(HTMLParser):
    """The dumped DOM's pictures, Table I cells and body attributes."""

    def __init__(self):
        super().__init__()
        self.images, self.cells, self.body = [], [], {}

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs)
        elif tag == "td" and "data-model" in attrs:
            self.cells.append(attrs)
        elif tag == "body":
            self.body = attrs


def test_the_page_stands_alone(reproduction):
    index, _ = reproduction
    text = index.read_text()
    # Nothing from the network: no remote source, link or font.
    assert not re.search(r"(src|href)=\"(https?:)?//", text), "a remote reference"
    assert "@import" not in text and "url(" not in text
    sources = re.findall(r'<img src="([^"]+)"', text)
    # table1.png, curves.png, the strip, the GIF and the saliency-parts chart
    assert len(sources) == 2 + 2 + 1
    for source in sources:
        assert (index.parent / source).is_file(), source
    assert "0.989 &plusmn; 0.005" in text  # the paper's SAC base cell
    assert "sac-seed2: config.toml" in text
    # The measured saliency: a part's mass with its interval, a part no frame showed left out.
    assert '<td data-part="marker" data-of="sac"' in text and "0.106 [0.05, 0.16]" in text
    assert 'data-part="claw_base"' not in text
    assert "sac looks at the marker" in text
    # What the table rests on, under its title.
    assert "SAC 3 (0, 1, 2)" in text and "Every run has the same config" in text


def test_chromium_loads_every_picture_and_the_numbers_are_the_csvs(reproduction, tmp_path):
    index, results = reproduction
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    assert browser, "chromium is missing: scripts/setup.sh installs it (apt-get install chromium)"
    dumped = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--allow-file-access-from-files",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--virtual-time-budget=5000",
            "--dump-dom",
            index.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    page = Page()
    page.feed(dumped)
    assert len(page.images) == 5
    assert all(image.get("data-loaded") == "1" for image in page.images), page.images
    assert page.body.get("data-images") == "5 5"
    with open(results / "table1.csv") as handle:
        rows = {(r["model"], r["scenario"]): float(r["mean"]) for r in csv.DictReader(handle)}
    shown = {(c["data-model"], c["data-scenario"]): float(c["data-value"]) for c in page.cells}
    assert shown == rows


def test_the_page_reads_table1_json(reproduction, tmp_path):
    # Neither the Markdown nor the CSV: the table, statistics and notes come from the JSON.
    _, results = reproduction
    data = json.loads((results / "table1.json").read_text())
    (results / "table1.md").unlink()
    (results / "table1.csv").unlink()
    text = report.report(results, tmp_path / "again").read_text()
    assert " ".join(table1.notes(data)) in text
    page = Page()
    page.feed(text)
    shown = {(c["data-model"], c["data-scenario"]): float(c["data-value"]) for c in page.cells}
    assert shown == {
        (model, scenario): numbers["mean"]
        for model, entry in data["models"].items()
        for scenario, numbers in entry["scenarios"].items()
    }
    # VACM against itself: no Welch's p, shown as n/a (null in the JSON).
    assert data["models"]["vacm"]["scenarios"]["base"]["welch_p_vacm"] is None
    assert '<td data-value="nan">n/a</td>' in text
    # The paired comparisons, one row each, from the JSON too.
    assert data["paired"] and 'id="paired"' in text
    shown_pairs = text.count("<tr><td>success</td>") + text.count("<tr><td>drop</td>")
    assert shown_pairs == len(data["paired"])
    (results / "table1.json").unlink()
    with pytest.raises(ValueError, match="has no table1.json"):
        report.report(results, tmp_path / "none")
