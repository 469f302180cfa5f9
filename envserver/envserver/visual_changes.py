"""Visual changes of paper section V-B (fig. 5): seeded, parameterised families.

Scenarios:

- ``"base"``: the training scene, untouched.
- ``"object_change"``: the valve's distinctive marking altered or obscured, drawn once per
  episode: the marker recoloured, removed or covered by a patch, and independently the valve
  recoloured and/or textured.
- ``"env_dynamics"``: every ``change_every`` steps (default every step), the floor's texture,
  tint and tiling, the valve platform's colour, and the direction, intensity and colour of
  every light (headlight included).
- ``"unseen_textures"``: drawn once per episode, the valve body and the floor each wear a
  texture of a pattern no other family draws (``UNSEEN_TEXTURE_PATTERNS``), from a bank of
  its own seed, in its own colours; marker, platform and lights stay the base scene's.
  Neither training (base) nor in-run evaluation (base) nor the two families above ever show
  these textures, so it measures robustness to a change nobody tuned against.

Each family is a dataclass of ranges (:class:`ObjectChangeConfig`,
:class:`EnvDynamicsConfig`, :class:`UnseenTexturesConfig`); the defaults are the evaluation
setting, and wider ranges, other marker modes or another ``texture_bank_seed`` give harder
or other variants. Everything is drawn from the generator the env seeds in
``reset(seed=...)``; only drawing state is touched (colours, textures, lights, render
groups), never physics, so a seed and an action sequence give the same valve trajectory in
every scenario.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from envserver.render import HIDDEN_GROUP

SCENARIOS = ("base", "object_change", "env_dynamics", "unseen_textures")
MARKER_MODES = ("recolor", "remove", "cover")
# "keep" leaves the marker as it is: not in the family, for ablations of its other members.
VALID_MARKER_MODES = (*MARKER_MODES, "keep")
TEXTURE_SIZE = 64  # texels per side of every generated texture
TEXTURE_PATTERNS = ("checker", "stripes", "noise", "gradient", "dots")
# Drawn only by the unseen-textures family: shapes the other banks never contain.
UNSEEN_TEXTURE_PATTERNS = ("rings", "zigzag", "cells")

# Names this module adds to ROBEL's model (see augment_spec).
FLOOR_TEXTURE = "vacm_floor_{}"
VALVE_TEXTURE = "vacm_valve_{}"
UNSEEN_TEXTURE = "vacm_unseen_{}"
VALVE_MATERIAL = "vacm_valve"
MARKER_COVER = "vacm_marker_cover"
COVER_GROUP = 2  # drawn with the valve; outside the inertia groups 3-5
# ROBEL's names.
FLOOR_MATERIAL = "MatPlane"
PLATFORM_MATERIAL = "plastic_transparent"
VALVE_MESH_MATERIAL = "plastic_white"
MARKER_SITE = "valve_mark"
# The marker capsule lies along the valve body's +y arm, on its top face (valve frame, m).
MARKER_CENTRE = (0.0, 0.0375, 0.073)
MARKER_HALF_LENGTH = 0.0375
MARKER_RADIUS = 0.003


def _as_range(name: str, value: Any, low: float, high: float) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (low, high) pair of numbers, got {value!r}") from None
    if not (low <= lo <= hi <= high):
        raise ValueError(f"{name} must satisfy {low} <= low <= high <= {high}, got {value!r}")
    return lo, hi


def _check_bank_size(size: Any) -> None:
    if int(size) < 1:
        raise ValueError(f"texture_bank_size must be >= 1, got {size!r}")


def _as_probability(name: str, value: Any) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return value


@dataclass(frozen=True)
class ObjectChangeConfig:
    """The object-change family, drawn once per episode.

    Attributes:
        marker_modes: what happens to the marker, one drawn uniformly per episode:
            ``"recolor"`` (a random colour), ``"remove"`` (not drawn), ``"cover"`` (a patch
            laid over part or all of it), or ``"keep"`` (unchanged; not in the default
            family, which always changes the marker, but lets an ablation draw the valve's
            changes alone).
        cover_fraction: (low, high) share of the marker's length the patch covers.
        valve_recolor_prob: probability that the valve body is recoloured.
        valve_texture_prob: probability that the valve body gets a texture from the bank.
        color_strength: 0 keeps original colours, 1 draws from the whole RGB cube.
        texture_bank_seed: seed of the valve texture bank (another seed: unseen textures).
        texture_bank_size: number of textures in the bank.
    """

    marker_modes: tuple[str, ...] = MARKER_MODES
    cover_fraction: tuple[float, float] = (0.6, 1.2)
    valve_recolor_prob: float = 0.5
    valve_texture_prob: float = 0.3
    color_strength: float = 1.0
    texture_bank_seed: int = 1
    texture_bank_size: int = 8

    def __post_init__(self) -> None:
        modes = tuple(self.marker_modes)
        if not modes or any(m not in VALID_MARKER_MODES for m in modes):
            raise ValueError(
                f"marker_modes must be a non-empty subset of {VALID_MARKER_MODES}, got {modes!r}"
            )
        object.__setattr__(self, "marker_modes", modes)
        object.__setattr__(
            self, "cover_fraction", _as_range("cover_fraction", self.cover_fraction, 0.0, 3.0)
        )
        for name in ("valve_recolor_prob", "valve_texture_prob", "color_strength"):
            object.__setattr__(self, name, _as_probability(name, getattr(self, name)))
        _check_bank_size(self.texture_bank_size)


@dataclass(frozen=True)
class EnvDynamicsConfig:
    """The environmental-dynamics family, drawn again every ``change_every`` steps.

    Attributes:
        change_every: steps between draws (1: every step, as in the paper).
        floor_texture_prob: probability that the floor shows a bank texture (else its own).
        floor_brightness: (low, high) multiplier of the floor's colour.
        texture_repeat: (low, high) tiles of the floor texture per metre.
        color_strength: 0 keeps original hues, 1 draws tints from the whole RGB cube.
        light_intensity: (low, high) multiplier of every light's diffuse and specular.
        light_direction_jitter: standard deviation of the perturbation of each light's
            direction (a unit vector) before it is normalised again.
        light_color_jitter: 0 keeps lights white, 1 gives fully random light colours.
        texture_bank_seed: seed of the floor texture bank (another seed: unseen textures).
        texture_bank_size: number of textures in the bank.
    """

    change_every: int = 1
    floor_texture_prob: float = 0.8
    floor_brightness: tuple[float, float] = (0.3, 1.2)
    texture_repeat: tuple[float, float] = (2.0, 12.0)
    color_strength: float = 0.8
    light_intensity: tuple[float, float] = (0.4, 1.8)
    light_direction_jitter: float = 0.5
    light_color_jitter: float = 0.3
    texture_bank_seed: int = 2
    texture_bank_size: int = 16

    def __post_init__(self) -> None:
        if int(self.change_every) < 1:
            raise ValueError(f"change_every must be >= 1, got {self.change_every!r}")
        for name in ("floor_texture_prob", "color_strength", "light_color_jitter"):
            object.__setattr__(self, name, _as_probability(name, getattr(self, name)))
        object.__setattr__(
            self,
            "floor_brightness",
            _as_range("floor_brightness", self.floor_brightness, 0.0, 4.0),
        )
        object.__setattr__(
            self, "texture_repeat", _as_range("texture_repeat", self.texture_repeat, 0.01, 100.0)
        )
        object.__setattr__(
            self, "light_intensity", _as_range("light_intensity", self.light_intensity, 0.0, 5.0)
        )
        if float(self.light_direction_jitter) < 0:
            raise ValueError(
                f"light_direction_jitter must be >= 0, got {self.light_direction_jitter!r}"
            )
        _check_bank_size(self.texture_bank_size)


@dataclass(frozen=True)
class UnseenTexturesConfig:
    """The unseen-textures family, drawn once per episode.

    Attributes:
        valve_texture_prob: probability that the valve body wears a texture of the bank.
        floor_texture_prob: probability that the floor does (another draw from the bank).
        texture_repeat: (low, high) tiles of the floor texture per metre (the valve's
            material keeps its own tiling).
        patterns: the bank's patterns, a subset of ``UNSEEN_TEXTURE_PATTERNS``.
        texture_bank_seed: seed of the bank (the other families use 1 and 2).
        texture_bank_size: number of textures in the bank.
    """

    valve_texture_prob: float = 1.0
    floor_texture_prob: float = 1.0
    texture_repeat: tuple[float, float] = (6.0, 16.0)
    patterns: tuple[str, ...] = UNSEEN_TEXTURE_PATTERNS
    texture_bank_seed: int = 3
    texture_bank_size: int = 8

    def __post_init__(self) -> None:
        patterns = tuple(self.patterns)
        if not patterns or any(p not in UNSEEN_TEXTURE_PATTERNS for p in patterns):
            raise ValueError(
                f"patterns must be a non-empty subset of {UNSEEN_TEXTURE_PATTERNS} (patterns "
                f"no other family draws), got {patterns!r}"
            )
        object.__setattr__(self, "patterns", patterns)
        for name in ("valve_texture_prob", "floor_texture_prob"):
            object.__setattr__(self, name, _as_probability(name, getattr(self, name)))
        object.__setattr__(
            self, "texture_repeat", _as_range("texture_repeat", self.texture_repeat, 0.01, 100.0)
        )
        _check_bank_size(self.texture_bank_size)


def make_config(cls, options: Any):
    """Builds a family config from ``None``, an instance, or a dict of its fields."""
    if options is None:
        return cls()
    if isinstance(options, cls):
        return options
    if not isinstance(options, dict):
        raise ValueError(f"{cls.__name__} options must be a dict, got {type(options).__name__}")
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(options) - fields)
    if unknown:
        raise ValueError(
            f"unknown {cls.__name__} option(s) {unknown}; valid options are {sorted(fields)}"
        )
    return cls(**options)


def make_texture(
    rng: np.random.Generator,
    size: int = TEXTURE_SIZE,
    patterns: tuple[str, ...] = TEXTURE_PATTERNS,
) -> np.ndarray:
    """One procedural RGB texture, ``(size, size, 3)`` uint8, of one of ``patterns``."""
    pattern = patterns[rng.integers(len(patterns))]
    colour_a, colour_b = rng.uniform(0, 1, size=(2, 3))
    yy, xx = np.mgrid[0:size, 0:size] / size
    if pattern == "checker":
        cells = rng.integers(2, 9)
        mix = ((np.floor(xx * cells) + np.floor(yy * cells)) % 2).astype(float)
    elif pattern == "stripes":
        angle = rng.uniform(0, np.pi)
        period = rng.uniform(0.08, 0.4)
        phase = (np.cos(angle) * xx + np.sin(angle) * yy) / period
        mix = (np.sin(2 * np.pi * phase) > 0).astype(float)
    elif pattern == "noise":
        coarse = rng.integers(3, 17)
        grid = rng.uniform(0, 1, size=(coarse, coarse)).astype(np.float32)
        mix = cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC).clip(0, 1)
    elif pattern == "gradient":
        angle = rng.uniform(0, 2 * np.pi)
        mix = np.cos(angle) * xx + np.sin(angle) * yy
        mix = (mix - mix.min()) / max(np.ptp(mix), 1e-6)
    elif pattern == "dots":
        cells = rng.integers(3, 9)
        fx, fy = (xx * cells) % 1 - 0.5, (yy * cells) % 1 - 0.5
        mix = (np.hypot(fx, fy) < rng.uniform(0.15, 0.45)).astype(float)
    elif pattern == "rings":  # concentric about a random centre
        cx, cy = rng.uniform(0, 1, size=2)
        period = rng.uniform(0.06, 0.25)
        mix = ((np.hypot(xx - cx, yy - cy) / period) % 1 < 0.5).astype(float)
    elif pattern == "zigzag":  # chevrons: a triangle wave across, bands along it
        teeth = rng.integers(2, 7)
        bands = rng.uniform(4, 12)
        offset = np.abs((xx * teeth) % 1 - 0.5)
        mix = (((yy + offset) * bands) % 1 < 0.5).astype(float)
    elif pattern == "cells":  # Voronoi cells in two colours
        sites = rng.uniform(0, 1, size=(int(rng.integers(4, 13)), 2))
        nearest = np.argmin(
            np.hypot(xx[..., None] - sites[:, 0], yy[..., None] - sites[:, 1]), axis=-1
        )
        mix = (rng.uniform(0, 1, len(sites)) < 0.5)[nearest].astype(float)
    else:
        raise ValueError(f"unknown texture pattern {pattern!r}")
    rgb = colour_a * (1 - mix[..., None]) + colour_b * mix[..., None]
    return (rgb * 255).round().astype(np.uint8)


def texture_bank(
    seed: int, count: int, patterns: tuple[str, ...] = TEXTURE_PATTERNS
) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [make_texture(rng, patterns=patterns) for _ in range(count)]


def augment_spec(spec, floor_bank_size: int, valve_bank_size: int, unseen_bank_size: int) -> None:
    """Adds what the visual changes draw with to ROBEL's model spec.

    Bank textures (their texels are written after compiling, by :class:`VisualChanges`), a
    material of the valve's own, and a patch that can cover the marker. The patch has no
    contact (contype = conaffinity = 0) and lies in geom group 2, outside the model's
    ``inertiagrouprange`` (3-5), so it adds neither contacts nor mass: the physics is
    ROBEL's (tested against the unaugmented model).
    """
    import mujoco

    banks = (
        (FLOOR_TEXTURE, floor_bank_size),
        (VALVE_TEXTURE, valve_bank_size),
        (UNSEEN_TEXTURE, unseen_bank_size),
    )
    for name, count in banks:
        for i in range(count):
            spec.add_texture(
                name=name.format(i),
                type=mujoco.mjtTexture.mjTEXTURE_2D,
                builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                width=TEXTURE_SIZE,
                height=TEXTURE_SIZE,
                rgb1=[1, 1, 1],
                rgb2=[0, 0, 0],
            )
    white = spec.material(VALVE_MESH_MATERIAL)
    valve_material = spec.add_material(
        name=VALVE_MATERIAL,
        rgba=list(white.rgba),
        specular=white.specular,
        shininess=white.shininess,
        texuniform=True,
        texrepeat=[30.0, 30.0],
    )
    del valve_material
    for geom in spec.body("valve").geoms:
        if geom.material == VALVE_MESH_MATERIAL:
            geom.material = VALVE_MATERIAL
    cx, cy, cz = MARKER_CENTRE
    spec.body("valve").add_geom(
        name=MARKER_COVER,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[2.5 * MARKER_RADIUS, MARKER_HALF_LENGTH, 0.001],
        pos=[cx, cy, cz + MARKER_RADIUS + 0.001],
        rgba=[0.2, 0.2, 0.2, 1.0],
        group=COVER_GROUP,
        contype=0,
        conaffinity=0,
    )


def _colour(rng: np.random.Generator, base: np.ndarray, strength: float) -> np.ndarray:
    """A colour between ``base`` (strength 0) and a uniform draw from the RGB cube (1)."""
    return (1 - strength) * base + strength * rng.uniform(0, 1, size=3)


class VisualChanges:
    """Applies a scenario's draws to one env's model and renderer groups."""

    def __init__(
        self,
        model,
        renderer,
        object_change: ObjectChangeConfig,
        env_dynamics: EnvDynamicsConfig,
        unseen_textures: UnseenTexturesConfig,
    ) -> None:
        import mujoco

        self.model = model
        self.renderer = renderer
        self.object_change = object_change
        self.env_dynamics = env_dynamics
        self.unseen_textures = unseen_textures

        def ident(kind, name):
            index = mujoco.mj_name2id(model, kind, name)
            if index < 0:
                raise ValueError(f"the model has no {kind.name} named {name!r}")
            return index

        mat, tex = mujoco.mjtObj.mjOBJ_MATERIAL, mujoco.mjtObj.mjOBJ_TEXTURE
        self.rgb_role = int(mujoco.mjtTextureRole.mjTEXROLE_RGB)
        self.floor_mat = ident(mat, FLOOR_MATERIAL)
        self.platform_mat = ident(mat, PLATFORM_MATERIAL)
        self.valve_mat = ident(mat, VALVE_MATERIAL)
        self.marker_site = ident(mujoco.mjtObj.mjOBJ_SITE, MARKER_SITE)
        self.cover_geom = ident(mujoco.mjtObj.mjOBJ_GEOM, MARKER_COVER)
        self.floor_textures = [
            ident(tex, FLOOR_TEXTURE.format(i)) for i in range(env_dynamics.texture_bank_size)
        ]
        self.valve_textures = [
            ident(tex, VALVE_TEXTURE.format(i)) for i in range(object_change.texture_bank_size)
        ]
        self.unseen = [
            ident(tex, UNSEEN_TEXTURE.format(i)) for i in range(unseen_textures.texture_bank_size)
        ]
        banks = (
            (self.floor_textures, env_dynamics.texture_bank_seed, TEXTURE_PATTERNS),
            (self.valve_textures, object_change.texture_bank_seed, TEXTURE_PATTERNS),
            (self.unseen, unseen_textures.texture_bank_seed, unseen_textures.patterns),
        )
        for ids, seed, patterns in banks:
            for tex_id, texels in zip(ids, texture_bank(seed, len(ids), patterns), strict=True):
                start = model.tex_adr[tex_id]
                model.tex_data[start : start + texels.size] = texels.reshape(-1)
                renderer.upload_texture(tex_id)
        # The cover patch exists only for object change.
        renderer.geom_group[self.cover_geom] = HIDDEN_GROUP
        self._base = self._snapshot()

    def _snapshot(self) -> dict[str, np.ndarray]:
        m, r = self.model, self.renderer
        return {
            "mat_rgba": m.mat_rgba.copy(),
            "mat_texid": m.mat_texid.copy(),
            "mat_texrepeat": m.mat_texrepeat.copy(),
            "site_rgba": m.site_rgba.copy(),
            "geom_rgba": m.geom_rgba.copy(),
            "geom_size": m.geom_size.copy(),
            "geom_pos": m.geom_pos.copy(),
            "light_diffuse": m.light_diffuse.copy(),
            "light_specular": m.light_specular.copy(),
            "light_dir": m.light_dir.copy(),
            "headlight_diffuse": m.vis.headlight.diffuse.copy(),
            "headlight_ambient": m.vis.headlight.ambient.copy(),
            "geom_group": r.geom_group.copy(),
            "site_group": r.site_group.copy(),
        }

    def restore(self) -> None:
        m, r, base = self.model, self.renderer, self._base
        for name in (
            "mat_rgba",
            "mat_texid",
            "mat_texrepeat",
            "site_rgba",
            "geom_rgba",
            "geom_size",
            "geom_pos",
            "light_diffuse",
            "light_specular",
            "light_dir",
        ):
            getattr(m, name)[:] = base[name]
        m.vis.headlight.diffuse[:] = base["headlight_diffuse"]
        m.vis.headlight.ambient[:] = base["headlight_ambient"]
        r.geom_group[:] = base["geom_group"]
        r.site_group[:] = base["site_group"]

    def begin_episode(self, scenario: str, rng: np.random.Generator) -> dict[str, Any]:
        """Resets to the base look and draws the episode's (and first step's) changes."""
        self.restore()
        self._episode: dict[str, Any] = {}
        self._step: dict[str, Any] = {}
        if scenario == "object_change":
            self._episode = self._draw_object_change(rng)
        if scenario == "env_dynamics":
            self._step = self._draw_env_dynamics(rng)
        if scenario == "unseen_textures":
            self._episode = self._draw_unseen_textures(rng)
        return {**self._episode, **self._step}

    def on_step(self, scenario: str, step: int, rng: np.random.Generator) -> dict[str, Any]:
        """Draws the per-step changes of ``step`` (1-based); returns the params in force."""
        if scenario == "env_dynamics" and step % self.env_dynamics.change_every == 0:
            self._step = self._draw_env_dynamics(rng)
        return {**self._episode, **self._step}

    def _draw_object_change(self, rng: np.random.Generator) -> dict[str, Any]:
        cfg, m, base = self.object_change, self.model, self._base
        params: dict[str, Any] = {}
        mode = cfg.marker_modes[rng.integers(len(cfg.marker_modes))]
        params["marker_mode"] = mode
        if mode == "recolor":
            rgb = rng.uniform(0, 1, size=3)
            m.site_rgba[self.marker_site, :3] = rgb
            params["marker_rgb"] = rgb.round(4).tolist()
        elif mode == "remove":
            self.renderer.site_group[self.marker_site] = HIDDEN_GROUP
        elif mode == "cover":
            fraction = rng.uniform(*cfg.cover_fraction)
            offset = rng.uniform(-0.3, 0.3) * MARKER_HALF_LENGTH
            rgb = rng.uniform(0, 1, size=3)
            self.renderer.geom_group[self.cover_geom] = COVER_GROUP
            m.geom_size[self.cover_geom, 1] = fraction * MARKER_HALF_LENGTH
            m.geom_pos[self.cover_geom, 1] = base["geom_pos"][self.cover_geom, 1] + offset
            m.geom_rgba[self.cover_geom, :3] = rgb
            params.update(cover_fraction=round(fraction, 4), cover_rgb=rgb.round(4).tolist())
        if rng.uniform() < cfg.valve_recolor_prob:
            rgb = _colour(rng, base["mat_rgba"][self.valve_mat, :3], cfg.color_strength)
            m.mat_rgba[self.valve_mat, :3] = rgb
            params["valve_rgb"] = rgb.round(4).tolist()
        if rng.uniform() < cfg.valve_texture_prob:
            index = int(rng.integers(len(self.valve_textures)))
            m.mat_texid[self.valve_mat, self.rgb_role] = self.valve_textures[index]
            params["valve_texture"] = index
        return params

    def _draw_unseen_textures(self, rng: np.random.Generator) -> dict[str, Any]:
        cfg, m = self.unseen_textures, self.model
        params: dict[str, Any] = {}
        for key, material, prob in (
            ("valve_texture", self.valve_mat, cfg.valve_texture_prob),
            ("floor_texture", self.floor_mat, cfg.floor_texture_prob),
        ):
            index = int(rng.integers(len(self.unseen)))  # drawn either way: one stream
            if rng.uniform() < prob:
                m.mat_texid[material, self.rgb_role] = self.unseen[index]
                # A textured material shows texel x rgba: white, so the texture's own colours.
                m.mat_rgba[material, :3] = 1.0
                params[key] = f"unseen_{index}"
        repeat = rng.uniform(*cfg.texture_repeat, size=2)
        if "floor_texture" in params:
            m.mat_texrepeat[self.floor_mat] = repeat
            params["floor_repeat"] = repeat.round(3).tolist()
        return params

    def _draw_env_dynamics(self, rng: np.random.Generator) -> dict[str, Any]:
        cfg, m, base = self.env_dynamics, self.model, self._base
        params: dict[str, Any] = {}
        if rng.uniform() < cfg.floor_texture_prob:
            index = int(rng.integers(len(self.floor_textures)))
            m.mat_texid[self.floor_mat, self.rgb_role] = self.floor_textures[index]
        else:
            index = -1
            m.mat_texid[self.floor_mat] = base["mat_texid"][self.floor_mat]
        params["floor_texture"] = index
        brightness = rng.uniform(*cfg.floor_brightness)
        tint = brightness * _colour(rng, np.ones(3), cfg.color_strength)
        m.mat_rgba[self.floor_mat, :3] = tint.clip(0, 1)
        repeat = rng.uniform(*cfg.texture_repeat, size=2)
        m.mat_texrepeat[self.floor_mat] = repeat
        platform = _colour(rng, base["mat_rgba"][self.platform_mat, :3], cfg.color_strength)
        m.mat_rgba[self.platform_mat, :3] = platform
        params.update(
            floor_rgb=tint.clip(0, 1).round(4).tolist(),
            floor_repeat=repeat.round(3).tolist(),
            platform_rgb=platform.round(4).tolist(),
        )
        scales = []
        for light in range(m.nlight):
            scale = rng.uniform(*cfg.light_intensity)
            colour = _colour(rng, np.ones(3), cfg.light_color_jitter)
            m.light_diffuse[light] = base["light_diffuse"][light] * scale * colour
            m.light_specular[light] = base["light_specular"][light] * scale * colour
            if cfg.light_direction_jitter > 0:
                # Unjittered lights keep their own direction, so that a config of identity
                # ranges draws the base scene exactly (the ablations' control).
                direction = base["light_dir"][light] + rng.normal(0, cfg.light_direction_jitter, 3)
                direction[2] = -abs(direction[2]) - 0.1  # keep lighting the scene from above
                m.light_dir[light] = direction / np.linalg.norm(direction)
            scales.append(round(float(scale), 4))
        head = rng.uniform(*cfg.light_intensity)
        m.vis.headlight.diffuse[:] = base["headlight_diffuse"] * head
        m.vis.headlight.ambient[:] = base["headlight_ambient"] * head
        params.update(light_scale=scales, headlight_scale=round(float(head), 4))
        return params
