"""ROBEL's assets: the cached, fixed copy; a clear error when robel is missing."""

import importlib.util

import mujoco
import numpy as np
import pytest

from envserver import assets, lod


def test_cached_copy_is_fixed_and_site_packages_untouched():
    scene = assets.valve_scene_path()
    assert scene.read_text().startswith("<?xml")
    original = assets.robel_package_dir() / assets.VALVE_SCENE
    assert original.read_text().startswith("<!--")
    assert not scene.is_relative_to(assets.robel_package_dir())


def test_cache_is_built_afresh(tmp_path, monkeypatch):
    monkeypatch.setenv("VACM_CACHE_DIR", str(tmp_path))
    scene = assets.valve_scene_path()
    assert scene.is_relative_to(tmp_path)
    model = mujoco.MjModel.from_xml_path(str(scene))
    assert model.nq == 19 and model.nu == 9
    assert assets.valve_scene_path() == scene  # second call reuses it
    assert not list(tmp_path.glob(".robel-*"))  # no staging folder left behind


def test_missing_robel_names_the_install_command(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "robel" else real(name, *a)
    )
    with pytest.raises(assets.AssetError, match=r"pip install --no-deps robel==0\.1\.2"):
        assets.valve_scene_path()


def test_wrong_robel_version_is_refused(monkeypatch):
    monkeypatch.setattr(assets.importlib.metadata, "version", lambda name: "0.1.0")
    with pytest.raises(assets.AssetError, match="robel 0.1.0 is installed"):
        assets.robel_package_dir()


def test_strip_before_xml_declaration():
    assert assets.strip_before_xml_declaration("<!-- c -->\n<?xml v?><a/>") == "<?xml v?><a/>"
    assert assets.strip_before_xml_declaration("<a/>") == "<a/>"


def test_vertex_clustering_simplifies_within_a_cell(tmp_path):
    source = (
        assets.valve_scene_path().parents[2] / "robel-scenes/dclaw/meshes/xh_base_high_poly.stl"
    )
    triangles = lod.read_stl(source)
    simplified = lod.cluster_vertices(triangles, 1.0)
    assert len(simplified) < len(triangles) / 2
    # Every kept vertex lies within one cell of the original's bounding box.
    low, high = triangles.reshape(-1, 3).min(0), triangles.reshape(-1, 3).max(0)
    kept = simplified.reshape(-1, 3)
    assert np.all(kept >= low - 1.0) and np.all(kept <= high + 1.0)
    path = tmp_path / "m.stl"
    lod.write_stl(path, simplified)
    np.testing.assert_allclose(lod.read_stl(path), simplified, atol=1e-4)
    cached = lod.simplified_mesh(source, 1.0, tmp_path / "cache")
    assert cached == lod.simplified_mesh(source, 1.0, tmp_path / "cache")


def test_read_stl_rejects_non_binary(tmp_path):
    path = tmp_path / "ascii.stl"
    path.write_text("solid x\nendsolid x\n" * 10)
    with pytest.raises(ValueError, match="not a binary STL"):
        lod.read_stl(path)
