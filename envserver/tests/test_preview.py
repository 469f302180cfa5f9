"""The fig. 5 preview tool writes a real picture."""

import cv2
import numpy as np
import pytest

from envserver import preview
from envserver.visual_changes import SCENARIOS


def test_preview_writes_a_row_per_scenario(tmp_path, capsys):
    out = tmp_path / "fig5.png"
    preview.main(["--out", str(out), "--steps", "0,20,40"])
    image = cv2.imread(str(out))
    assert image is not None
    height, width, _ = image.shape
    size = 32
    assert width == preview.GAP + 3 * (size * preview.SCALE + preview.GAP)
    rows = preview.TITLE_HEIGHT + len(SCENARIOS) * (
        preview.TITLE_HEIGHT + size + preview.GAP + size * preview.SCALE + preview.GAP
    )
    assert height == rows
    assert image.std() > 20  # not blank
    assert "wrote" in capsys.readouterr().out


def test_preview_rejects_bad_steps(tmp_path):
    with pytest.raises(SystemExit):
        preview.main(["--out", str(tmp_path / "x.png"), "--steps", "0,200"])
    with pytest.raises(SystemExit):
        preview.main(["--out", str(tmp_path / "x.png"), "--steps", "a,b"])


def test_compose_places_native_and_upscaled_frames():
    frame = np.random.default_rng(0).integers(0, 255, (32, 32, 3), dtype=np.uint8)
    figure = preview.compose({"base": [frame]}, [0])
    top = preview.TITLE_HEIGHT * 2
    left = preview.GAP + (32 * preview.SCALE - 32) // 2
    np.testing.assert_array_equal(figure[top : top + 32, left : left + 32], frame)


def test_ablations_draw_a_row_per_member(tmp_path):
    from envserver.ablations import MEMBERS

    out = tmp_path / "members.png"
    preview.main(["--out", str(out), "--steps", "0,40", "--ablations", "object_change"])
    image = cv2.imread(str(out))
    size = 32
    block = preview.TITLE_HEIGHT + size + preview.GAP + size * preview.SCALE + preview.GAP
    assert image.shape[0] == preview.TITLE_HEIGHT + len(MEMBERS["object_change"]) * block
    # Row "none" is the base scene, row "marker removed" is not.
    none = image[preview.TITLE_HEIGHT : preview.TITLE_HEIGHT + block].astype(int)
    removed = image[preview.TITLE_HEIGHT + 2 * block : preview.TITLE_HEIGHT + 3 * block]
    base = preview.episode_frames("base", 0, [0, 40], size)
    top = preview.TITLE_HEIGHT * 2
    left = preview.GAP + (size * preview.SCALE - size) // 2
    np.testing.assert_array_equal(image[top : top + size, left : left + size][..., ::-1], base[0])
    assert np.abs(none[preview.TITLE_HEIGHT :] - removed[preview.TITLE_HEIGHT :]).mean() > 0
