"""ROBEL's D'Claw valve assets, loaded from the installed ``robel`` package.

ROBEL 0.1.2 ships its MJCF files with a license comment *before* the ``<?xml ...?>``
declaration, which current MuJoCo rejects. We never edit site-packages: the asset trees are
copied once into a cache folder (``$VACM_CACHE_DIR``, default ``~/.cache/vacm``) and the
comment is stripped there. The copy is keyed by the robel version and by
:data:`FIX_REVISION`, and is published with an atomic rename so concurrent env workers that
start together never see a half-written cache.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import shutil
import tempfile
from pathlib import Path

ROBEL_VERSION = "0.1.2"
INSTALL_COMMAND = f"pip install --no-deps robel=={ROBEL_VERSION}"
# Bump when the way the cached copy is made changes, so stale caches are rebuilt.
FIX_REVISION = 1
# Relative to robel's package folder: the scene file and the trees it includes.
VALVE_SCENE = Path("dclaw/assets/dclaw3xh_valve3_v0.xml")
COPIED_TREES = (Path("dclaw/assets"), Path("robel-scenes"))


class AssetError(RuntimeError):
    """ROBEL's assets are missing or are not the expected version."""


def robel_package_dir() -> Path:
    """The installed ``robel`` package folder, found without importing it.

    Importing robel would pull in the obsolete ``gym`` and ``mujoco_py``; only its files are
    used.
    """
    spec = importlib.util.find_spec("robel")
    if spec is None or not spec.submodule_search_locations:
        raise AssetError(
            "ROBEL's assets are missing: the Python package 'robel' is not installed. "
            f"Install it with `{INSTALL_COMMAND}` (no dependencies: only its XML and STL "
            "files are used)."
        )
    root = Path(next(iter(spec.submodule_search_locations)))
    try:
        version = importlib.metadata.version("robel")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    if version != ROBEL_VERSION:
        raise AssetError(
            f"robel {version} is installed at {root}, but the valve task is defined on "
            f"robel {ROBEL_VERSION}. Install it with `{INSTALL_COMMAND}`."
        )
    scene = root / VALVE_SCENE
    if not scene.is_file():
        raise AssetError(
            f"ROBEL's valve scene {scene} is missing: the robel install is incomplete. "
            f"Reinstall it with `{INSTALL_COMMAND}`."
        )
    return root


def cache_root() -> Path:
    return Path(os.environ.get("VACM_CACHE_DIR", Path.home() / ".cache" / "vacm"))


def strip_before_xml_declaration(text: str) -> str:
    """Drops whatever precedes ``<?xml``: MuJoCo requires the declaration to come first."""
    start = text.find("<?xml")
    return text[start:] if start > 0 else text


def valve_scene_path() -> Path:
    """Path of the fixed, cached copy of ROBEL's ``dclaw3xh_valve3_v0.xml``.

    Builds the cache on first use.
    """
    source = robel_package_dir()
    target = cache_root() / f"robel-{ROBEL_VERSION}-fix{FIX_REVISION}"
    scene = target / VALVE_SCENE
    if scene.is_file():
        return scene
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".robel-", dir=target.parent))
    try:
        for tree in COPIED_TREES:
            shutil.copytree(source / tree, staging / tree)
        for xml in staging.rglob("*.xml"):
            text = xml.read_text(encoding="utf-8")
            fixed = strip_before_xml_declaration(text)
            if fixed != text:
                xml.write_text(fixed, encoding="utf-8")
        try:
            staging.rename(target)
        except OSError:
            # Another process published the same cache first; theirs is identical.
            if not scene.is_file():
                raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return scene
