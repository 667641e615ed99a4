"""Rendered rollouts: 10-frame videos on CPU whose frames change and show the goal marker's colour
where the goal projects. MuJoCo renders in a subprocess, so its ``MUJOCO_GL`` is set before
mujoco is imported whatever other test modules imported first."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from policies import random_layers, write_policy

import mjx_reach
from hardware import widowx
from hardware.policy import load_policy
from hardware.runner import Runner

ROOT = Path(__file__).resolve().parents[1]
GOAL_SEED = 3
FRAMES = 10
BAND = 30  # rows of the overlay band at the top of a 240-row frame

PROBE = "import mujoco; mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8)"

# Renders a policy's first 9 steps (10 frames) and reports the goal in pixels, projected with
# the camera MuJoCo itself rendered from (the two eyes of the scene's GL camera, averaged).
RENDER = f"""
import json, sys
import mujoco, numpy as np
from hardware import widowx
from hardware.policy import load_policy
from mjx_reach import render
policy_path, out, log = sys.argv[1:4]
render.render_policy(policy_path, out, episodes=1, seed={GOAL_SEED}, max_steps={FRAMES - 1})
render.render_replay(log, out, policy_path)
goal = render.policy_goals(load_policy(policy_path), 1, {GOAL_SEED})[0]
r = render.MujocoRenderer(320, 240)
r.frame(np.asarray(widowx.RESET_POSE), goal, goal[None])
cams = r._renderer.scene.camera
eye, forward, up = (np.mean([getattr(c, k) for c in cams], axis=0)
                    for k in ("pos", "forward", "up"))
fovy = 2 * np.degrees(np.arctan(cams[0].frustum_top / cams[0].frustum_near))
pixels = [render.project(p, eye, forward, up, fovy, 320, 240).tolist()
          for p in (goal, goal - [0.0, 0.0, 0.06])]
r.close()
print(json.dumps({{"goal": goal.tolist(), "pixels": pixels}}))
"""


def _gl_backend() -> str | None:
    """The first of osmesa/egl in which MuJoCo can make an offscreen context, else None."""
    for gl in ("osmesa", "egl"):
        env = {**os.environ, "MUJOCO_GL": gl}
        if subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True).returncode:
            continue
        return gl
    return None


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory) -> Path:
    """A random tanh policy for Env2 with the goal layout; it moves the arm a little every step."""
    layers = random_layers(np.random.default_rng(0), "goal", (32,), weight="fan_in", bias=0.5)
    path = tmp_path_factory.mktemp("policy") / "seed_0" / "policy.npz"
    return write_policy(path, layers, goal="random", algorithm="test")


def _green(patch: np.ndarray) -> bool:
    """Whether a patch holds a pixel of the goal marker's green (0, 1, 0)."""
    r, g, b = (patch[..., i].astype(int) for i in range(3))
    return bool(np.any((g > 120) & (g > r + 50) & (g > b + 50)))


def _patch(frame: np.ndarray, pixel, half: int = 2) -> np.ndarray:
    col, row = (int(round(v)) for v in pixel)
    return frame[max(row - half, 0) : row + half + 1, max(col - half, 0) : col + half + 1]


def _write_log(path: Path, goal) -> Path:
    """A three-step robot runner log: the arm at the reset pose, then two small moves."""
    from hardware.kinematics import end_effector

    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, Runner.CSV_FIELDS, extrasaction="ignore")
        writer.writeheader()
        for k in range(3):
            q = np.asarray(widowx.RESET_POSE) + 0.1 * k
            ee = end_effector(q)
            row = {"episode": 0, "step": k, "time": 0.1 * k, "distance": 0.0}
            row |= {f"q_{n}": v for n, v in zip(widowx.ACTUATED, q, strict=True)}
            row |= dict(
                zip(
                    ("ee_x", "ee_y", "ee_z", "goal_x", "goal_y", "goal_z"),
                    [*ee, *goal],
                    strict=True,
                )
            )
            writer.writerow(row)
    return path


@pytest.mark.slow
@pytest.mark.timeout(600)  # 100 s under load: a hung GL context, not a slow host
def test_mujoco_render_shows_goal_marker(policy_file, tmp_path):
    gl = _gl_backend()
    if gl is None:
        pytest.skip(
            "no OpenGL backend for MuJoCo offscreen rendering (MUJOCO_GL=osmesa needs "
            "the Debian package libosmesa6, egl a GPU driver)"
        )
    log = _write_log(tmp_path / "episode_000.csv", goal=[0.1, 0.05, 0.3])
    env = {**os.environ, "MUJOCO_GL": gl, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", RENDER, str(policy_file), str(tmp_path), str(log)],
        env=env,
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    goal_px, below_px = report["pixels"]

    for suffix in (".mp4", ".gif"):
        frames = np.asarray(imageio.mimread(tmp_path / f"seed_0_episode_0{suffix}"))[..., :3]
        assert frames.shape == (FRAMES, 240, 320, 3)
        scene = frames[:, BAND:].astype(int)
        changed = [np.abs(scene[i + 1] - scene[i]).max() > 40 for i in range(FRAMES - 1)]
        assert all(changed), f"{suffix}: the arm did not move between frames {changed}"
        assert all(_green(_patch(f, goal_px)) for f in frames), f"{suffix}: no goal at {goal_px}"
        assert not any(_green(_patch(f, below_px)) for f in frames), "green away from the goal"

    side = np.asarray(imageio.mimread(tmp_path / "episode_000_vs_sim.mp4"))
    assert side.shape[2] == 640, "replay and its simulated twin side by side"
    assert side.shape[0] == 101, "the twin's full episode (100 steps + reset)"


def test_pybullet_render_shows_goal_marker(policy_file, tmp_path):
    pytest.importorskip("pybullet")
    from mjx_reach import render

    render.render_policy(
        policy_file,
        tmp_path,
        episodes=1,
        seed=GOAL_SEED,
        backend="pybullet",
        max_steps=FRAMES - 1,
        gif=False,
    )
    frames = np.asarray(imageio.mimread(tmp_path / "seed_0_episode_0.mp4"))
    assert frames.shape == (FRAMES, 240, 320, 3)
    assert np.abs(np.diff(frames[:, BAND:].astype(int), axis=0)).max() > 40
    goal = render.policy_goals(load_policy(policy_file), 1, GOAL_SEED)[0]
    pixel = render.Camera().project(goal, 320, 240)
    assert all(_green(_patch(f, pixel)) for f in frames), f"no goal marker at {pixel}"


def test_read_log_takes_the_runner_columns(tmp_path):
    from mjx_reach import render

    trace = render.read_log(_write_log(tmp_path / "episode_000.csv", goal=[0.1, 0.0, 0.3]))
    assert trace.joints.shape == (3, 6) and trace.ee.shape == (3, 3) and trace.steps == 2
    np.testing.assert_allclose(trace.goal, [0.1, 0.0, 0.3])
    np.testing.assert_allclose(trace.joints[0], widowx.RESET_POSE)


@pytest.mark.slow
def test_import_sets_no_environment_variable():
    """``MUJOCO_GL`` is chosen when a MuJoCo renderer is made, not when the package is imported."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    code = (
        "import os; before = dict(os.environ); import mjx_reach.render; "
        "print(sorted(set(os.environ.items()) ^ set(before.items())))"
    )
    env["PYTHONPATH"] = str(ROOT)
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "[]"


def test_mjx_and_mujoco_captures_play_the_same_episode(policy_file):
    """In kinematic mode both capture paths (MJX scan, MuJoCo C loop) give one trajectory, on the
    evaluation's goals."""
    from mjx_reach import render
    from mjx_reach.episodes import episode_goals

    policy = load_policy(policy_file)
    goals = render.policy_goals(policy, 2, GOAL_SEED)
    env = mjx_reach.make("WidowxReach-Random-v0", obs="goal")
    np.testing.assert_array_equal(goals, episode_goals(env, 2, GOAL_SEED))
    mjx = render.mjx_traces(policy, 2, GOAL_SEED, max_steps=FRAMES - 1)
    cpu = render.gym_traces(policy, goals, "mujoco", max_steps=FRAMES - 1)
    for a, b in zip(mjx, cpu, strict=True):
        assert a.ee.shape == b.ee.shape == (FRAMES, 3) and a.steps == b.steps == 100
        np.testing.assert_allclose(a.goal, b.goal, atol=1e-6)
        np.testing.assert_allclose(a.ee, b.ee, atol=1e-3)
        assert np.linalg.norm(a.ee[-1] - a.ee[0]) > 0.005  # the arm moved


@pytest.mark.slow
@pytest.mark.parametrize("user", [None, "glfw"])
def test_choose_gl_keeps_the_users_choice(user):
    """Unset, ``choose_gl`` picks a headless backend and says so; set, it is left alone."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    env["PYTHONPATH"] = str(ROOT)
    if user:
        env["MUJOCO_GL"] = user
    code = (
        "import os; from mjx_reach.render import choose_gl; "
        "print(choose_gl(), os.environ['MUJOCO_GL'])"
    )
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    chosen, in_env = done.stdout.split()
    assert chosen == in_env and chosen in ((user,) if user else ("egl", "osmesa"))
