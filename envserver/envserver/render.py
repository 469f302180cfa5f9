"""Headless offscreen rendering of small camera frames.

Backend: ``MUJOCO_GL`` is respected when set. Otherwise :func:`choose_gl_backend` picks EGL
(Mesa's llvmpipe software renderer on a machine without a GPU) and falls back to OSMesa when
no EGL library is installed. It must run before ``mujoco`` is first imported, which is why
``envserver/__init__.py`` calls it first thing.

Quality levels (``quality=``):

- ``"full"``: the scene as its MJCF asks (shadows, 4x multisampling, reflections). About
  250-400 ms for a 32x32 frame on the software renderer.
- ``"design"``: docs/design.md's settings, shadows, multisampling and reflections off (~17 ms).
- ``"fast"`` (default): ``"design"`` plus two savings. View-volume culling: each frame,
  every geom and site whose bounding sphere lies wholly outside the camera's view volume
  (its four sides, and its near and far clipping planes) is left out of the scene; those
  are mostly the claw's motors above and around the top-down camera, and what is culled
  cannot cover a pixel. Simplified visual meshes (:mod:`envserver.lod`) for what remains.
  The frame stays the same picture (tested: mean absolute difference at most 1/255).
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes.util
import os
import weakref

import numpy as np

QUALITIES = ("fast", "design", "full")
# Group that no render option draws: culled or hidden geoms and sites are parked here.
HIDDEN_GROUP = 5
# Renderers still open at exit are closed while the GL bindings are still importable.
_OPEN_RENDERERS: weakref.WeakSet = weakref.WeakSet()
atexit.register(lambda: [r.close() for r in list(_OPEN_RENDERERS)])


def load_bundled_llvm_first() -> bool:
    """Imports triton, when it is installed, before any GL context exists; returns whether.

    Mesa's software renderer loads the system's libLLVM; triton (which PyTorch imports
    lazily, e.g. on the first optimiser) carries an LLVM of its own, and loading it after
    Mesa's crashes the process (SIGSEGV), whatever the renderer or ``TORCHDYNAMO_DISABLE``.
    Loaded first, both live side by side. So that importing torch, creating an optimiser or
    training with Stable-Baselines3 works in any order after ``import envserver``, triton is
    loaded here (~0.6 s, once). Without triton installed this does nothing.
    """
    import importlib.util
    import sys

    if "triton" in sys.modules:
        return True
    if importlib.util.find_spec("triton") is None:
        return False
    try:
        import triton  # noqa: F401
    except Exception:  # noqa: BLE001 (a broken triton must not stop the envs)
        return False
    return True


def choose_gl_backend() -> str:
    """Sets ``MUJOCO_GL`` unless the user did, and returns the backend in force.

    Also sets ``LP_NUM_THREADS=0`` unless the user did: llvmpipe then rasterises in the
    calling thread. At 32x32 its worker threads cost more than they give (measured: 4.9 ms
    against 5.7 ms a frame), and env workers already keep every core busy.
    """
    os.environ.setdefault("LP_NUM_THREADS", "0")
    load_bundled_llvm_first()
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        return chosen
    if ctypes.util.find_library("EGL"):
        chosen = "egl"
    elif ctypes.util.find_library("OSMesa"):
        chosen = "osmesa"
    else:
        # Leave it unset: mujoco then tries its own default, and the renderer's error
        # message below names the packages to install.
        return "none"
    os.environ["MUJOCO_GL"] = chosen
    return chosen


class RenderError(RuntimeError):
    """No offscreen OpenGL context could be made."""


class FrameRenderer:
    """Renders one camera of one model into ``(height, width, 3)`` uint8 frames.

    One instance owns one OpenGL context; :meth:`close` releases it.
    """

    def __init__(
        self,
        model,
        width: int,
        height: int,
        camera: str,
        quality: str = "fast",
    ) -> None:
        import mujoco

        if quality not in QUALITIES:
            raise ValueError(f"unknown render quality {quality!r}; expected one of {QUALITIES}")
        self._mujoco = mujoco
        self.model = model
        self.quality = quality
        self.camera_name = camera
        self.camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self.camera_id < 0:
            names = [
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)
            ]
            raise ValueError(f"unknown camera {camera!r}; the model has {names}")
        if quality != "full":
            model.vis.quality.offsamples = 0
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as error:  # mujoco raises several types for a missing GL stack
            raise RenderError(
                f"cannot create an offscreen OpenGL context with MUJOCO_GL="
                f"{os.environ.get('MUJOCO_GL', '(unset)')}: {error}. Headless rendering needs "
                "Mesa's EGL (apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or OSMesa "
                "(apt-get install libosmesa6, then MUJOCO_GL=osmesa)."
            ) from error
        if quality != "full":
            flags = self._renderer.scene.flags
            flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.option = mujoco.MjvOption()
        self._frame = np.empty((height, width, 3), dtype=np.uint8)
        # Groups as the model (and the visual changes) want them; culling works on copies.
        self.geom_group = model.geom_group.copy()
        self.site_group = model.site_group.copy()
        self._geom_always = model.geom_rbound <= 0  # planes: infinite extent
        self._site_rbound = model.site_size.sum(axis=1)  # conservative for every site type
        self._aspect = width / height
        self._znear = model.vis.map.znear * model.stat.extent
        self._zfar = model.vis.map.zfar * model.stat.extent
        _OPEN_RENDERERS.add(self)

    def _visible(self, centres: np.ndarray, radii: np.ndarray, data) -> np.ndarray:
        """Whether each bounding sphere may intersect the camera's view volume."""
        cam_pos = data.cam_xpos[self.camera_id]
        cam_rot = data.cam_xmat[self.camera_id].reshape(3, 3)
        # Camera frame: x right, y up, looking along -z.
        local = (centres - cam_pos) @ cam_rot
        depth = -local[:, 2]
        tan_y = np.tan(np.deg2rad(self.model.cam_fovy[self.camera_id]) / 2)
        tan_x = tan_y * self._aspect
        # Distance from a point to a side plane through the eye, measured along x (or y):
        # the sphere is out if it lies beyond the plane by more than r * sec(half-angle).
        in_x = np.abs(local[:, 0]) - depth * tan_x <= radii * np.sqrt(1 + tan_x**2)
        in_y = np.abs(local[:, 1]) - depth * tan_y <= radii * np.sqrt(1 + tan_y**2)
        # MuJoCo clips at znear and zfar (fractions of the model's extent).
        in_depth = (depth + radii > self._znear) & (depth - radii < self._zfar)
        return in_x & in_y & in_depth

    def render(self, data) -> np.ndarray:
        """Renders the current state; returns a frame the caller owns."""
        model = self.model
        if self.quality == "fast":
            geoms = self._visible(data.geom_xpos, model.geom_rbound, data) | self._geom_always
            model.geom_group[:] = np.where(geoms, self.geom_group, HIDDEN_GROUP)
            sites = self._visible(data.site_xpos, self._site_rbound, data)
            model.site_group[:] = np.where(sites, self.site_group, HIDDEN_GROUP)
        else:
            model.geom_group[:] = self.geom_group
            model.site_group[:] = self.site_group
        self._renderer.update_scene(data, camera=self.camera_id, scene_option=self.option)
        self._renderer.render(out=self._frame)
        return self._frame.copy()

    def segment(self, data) -> tuple[np.ndarray, np.ndarray]:
        """Per pixel, the ``mjtObj`` type and id of what is drawn there (-1 for nothing).

        Drawn without culling: a mask for tests and analysis, not a hot path.
        """
        model = self.model
        model.geom_group[:] = self.geom_group
        model.site_group[:] = self.site_group
        self._renderer.enable_segmentation_rendering()
        try:
            self._renderer.update_scene(data, camera=self.camera_id, scene_option=self.option)
            seg = self._renderer.render()
        finally:
            self._renderer.disable_segmentation_rendering()
        return seg[..., 1].copy(), seg[..., 0].copy()

    def upload_texture(self, texture_id: int) -> None:
        """Sends a texture the caller changed in ``model.tex_data`` to the GPU."""
        self._mujoco.mjr_uploadTexture(self.model, self._renderer._mjr_context, texture_id)

    def close(self) -> None:
        renderer, self._renderer = getattr(self, "_renderer", None), None
        if renderer is not None:
            renderer.close()

    @property
    def closed(self) -> bool:
        return self._renderer is None

    def __del__(self) -> None:
        # Contexts are finite; a forgotten env should not keep one alive.
        with contextlib.suppress(Exception):
            self.close()
