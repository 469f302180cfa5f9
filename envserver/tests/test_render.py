"""Rendering: the fast path is the same picture, contexts are released, no growth."""

import os
import subprocess
import sys

import numpy as np
import pytest

from envserver.policies import gait_action
from envserver.render import choose_gl_backend
from envserver.valve_env import EPISODE_STEPS


def gait_frames(env, seed=0):
    observation, _ = env.reset(seed=seed)
    frames = [observation["image"]]
    for step in range(EPISODE_STEPS):
        frames.append(env.step(gait_action(env, step))[0]["image"])
    return np.array(frames).astype(int)


@pytest.mark.parametrize("scenario", ["base", "env_dynamics"])
def test_fast_render_is_the_same_picture(make_env, scenario):
    fast = make_env(action_mode="robel", scenario=scenario)
    design = make_env(action_mode="robel", scenario=scenario, render_quality="design")
    difference = np.abs(gait_frames(fast) - gait_frames(design))
    # At most 1/255 on average over the episode's frames (0-255 scale).
    assert difference.mean() <= 1.0
    # And no frame far off.
    assert difference.mean(axis=(1, 2, 3)).max() <= 4.0


def test_close_releases_the_renderer(make_env):
    env = make_env()
    env.reset(seed=0)
    renderer = env.unwrapped.renderer
    assert not renderer.closed
    env.close()
    assert renderer.closed
    env.close()  # twice is fine


def _rss_mib() -> float:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_no_growth_over_10000_resets(make_env):
    env = make_env(scenario="env_dynamics")
    for seed in range(300):
        env.reset(seed=seed)
    before = _rss_mib()
    for seed in range(10_000):
        env.reset(seed=seed)
    growth = _rss_mib() - before
    assert growth < 8, f"resident memory grew {growth:.1f} MiB over 10,000 resets"


def test_no_growth_over_many_envs(make_env):
    import gymnasium as gym

    def cycle():
        env = gym.make("vacm/ValveScrew-v0")
        env.reset(seed=0)
        env.step(env.action_space.sample())
        env.close()

    for _ in range(3):
        cycle()
    before = _rss_mib()
    for _ in range(15):
        cycle()
    growth = _rss_mib() - before
    assert growth < 30, f"resident memory grew {growth:.1f} MiB over 15 env lifetimes"


def test_user_choice_of_backend_is_respected(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert choose_gl_backend() == "osmesa"
    assert os.environ["MUJOCO_GL"] == "osmesa"


FRAME_SCRIPT = """
import sys, numpy as np, gymnasium as gym, envserver
env = gym.make("vacm/ValveScrew-v0", scenario="env_dynamics")
observation, _ = env.reset(seed=3)
np.save(sys.argv[1], observation["image"])
print(envserver.GL_BACKEND)
env.close()
"""


def test_osmesa_fallback_renders_the_same_frame(tmp_path):
    frames = {}
    for backend in ("egl", "osmesa"):
        out = tmp_path / f"{backend}.npy"
        # PyOpenGL's platform follows MUJOCO_GL unless set; the parent's would leak in.
        env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
        env["MUJOCO_GL"] = backend
        result = subprocess.run(
            [sys.executable, "-c", FRAME_SCRIPT, str(out)],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip().splitlines()[-1] == backend
        frames[backend] = np.load(out).astype(int)
    assert np.abs(frames["egl"] - frames["osmesa"]).mean() <= 1.0


@pytest.mark.parametrize(
    "order",
    [
        "import torch; import envserver; import gymnasium as gym; {make}; {optimiser}",
        "import envserver; import gymnasium as gym; {make}; import torch; {optimiser}",
        "import gymnasium as gym; import envserver; {make}; import torch, triton; {optimiser}",
    ],
    ids=["torch-first", "torch-after-the-env", "triton-imported-last"],
)
def test_torch_and_the_renderer_live_in_one_process_in_any_order(order):
    """Mesa's LLVM and triton's used to crash the process (SIGSEGV) when triton came
    second: ``render.load_bundled_llvm_first`` loads triton before any GL context."""
    code = order.format(
        make="env = gym.make('vacm/ValveScrew-v0'); env.reset(seed=0); env.render()",
        optimiser="torch.optim.Adam([torch.zeros(1, requires_grad=True)]); print('ok')",
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert done.stdout.strip().endswith("ok")
