"""VACM's environment side: the valve-rotation task as gymnasium envs, and their gRPC service.

Importing the package registers ``vacm/ValveScrew-v0``; ``gymnasium.make("envserver:
vacm/ValveScrew-v0")`` imports it for you. The OpenGL backend is chosen here, before anything
imports ``mujoco`` (see :mod:`envserver.render`).
"""

from envserver.render import choose_gl_backend

GL_BACKEND = choose_gl_backend()

from envserver.registration import register_envs  # noqa: E402

__version__ = "0.1.0"

register_envs()
