"""Videos of policies: rendered rollouts, grids of MJX episodes, replays of robot logs.

An episode is first reduced to a ``Trace`` (joints and end effector at every step, and the goal)
by ``capture``: deterministic episodes of an exported policy on the Gymnasium env (``mujoco`` or
``pybullet`` backend, no JAX code runs) or on the batched JAX env (``mjx``) — the evaluation's
own episode loops and goals (``mjx_reach.episodes``), so episode ``i`` of a video is episode
``i`` of ``mjx-reach eval`` — or a robot runner ``--log`` CSV. A renderer (``renderers``:
``MujocoRenderer`` offscreen, ``BulletRenderer`` PyBullet's TinyRenderer) draws each step from
the ``camera`` with the goal marker and the end-effector trail; ``video`` stamps the step, the
distance and the success radii reached, tiles grids and writes MP4/GIF; ``commands`` holds the
entry points::

    mjx-reach render --run demo --episodes 4
    mjx-reach view runs/demo/seed_0/policy.npz --episodes 5   # needs a display

Importing the package sets no environment variable: ``MUJOCO_GL`` is chosen when a
``MujocoRenderer`` is made, and only if the user did not choose it.
"""

from mjx_reach.render.camera import Camera, project
from mjx_reach.render.capture import Trace, gym_traces, mjx_traces, policy_goals, read_log
from mjx_reach.render.commands import render, render_grid, render_policy, render_replay, view
from mjx_reach.render.renderers import BulletRenderer, MujocoRenderer, choose_gl, make_renderer
from mjx_reach.render.video import overlay, render_trace, tile, write_video

__all__ = [
    "BulletRenderer",
    "Camera",
    "MujocoRenderer",
    "Trace",
    "choose_gl",
    "gym_traces",
    "make_renderer",
    "mjx_traces",
    "overlay",
    "policy_goals",
    "project",
    "read_log",
    "render",
    "render_grid",
    "render_policy",
    "render_replay",
    "render_trace",
    "tile",
    "view",
    "write_video",
]
