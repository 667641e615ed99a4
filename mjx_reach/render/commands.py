"""Rendering's entry points: episode videos of a policy file, MJX grids, robot-log replays
(``mjx-reach render``) and the interactive viewer (``mjx-reach view``)."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from hardware import widowx
from hardware.policy import Policy, load_policy
from mjx_reach.episodes import EVAL_SEED
from mjx_reach.errors import ConfigError
from mjx_reach.render.capture import gym_traces, mjx_traces, policy_goals, read_log
from mjx_reach.render.renderers import (
    BACKENDS,
    MujocoRenderer,
    add_trail,
    make_renderer,
    scene_model,
    set_pose,
)
from mjx_reach.render.video import render_trace, tile, write_video
from mjx_reach.rundir import run_path


def render_policy(
    policy_path,
    out_dir,
    episodes: int = 4,
    seed: int = EVAL_SEED,
    backend: str = "mujoco",
    grid: int = 0,
    size=(320, 240),
    gif: bool = True,
    max_steps: int | None = None,
) -> list[Path]:
    """Episode videos (MP4, and GIF) of a policy file, and a grid video of ``grid`` MJX episodes.

    Files are named after the policy's seed directory (``seed_0_episode_1.mp4``, ``..._grid.mp4``).
    A fixed-goal policy's episodes are all alike: it gets one (``distinct_episodes``).
    """
    policy = load_policy(policy_path)
    episodes = distinct_episodes(policy, episodes)
    stem = Path(policy_path).parent.name
    out_dir = Path(out_dir)
    if backend == "mjx":
        traces = mjx_traces(policy, episodes, seed, max_steps)
    else:
        traces = gym_traces(policy, policy_goals(policy, episodes, seed), backend, max_steps)
    written = []
    renderer = make_renderer(backend, *size)
    try:
        for i, trace in enumerate(traces):
            frames = render_trace(renderer, trace)
            for suffix in (".mp4", ".gif") if gif else (".mp4",):
                written.append(write_video(out_dir / f"{stem}_episode_{i}{suffix}", frames))
    finally:
        renderer.close()
    if grid:
        written.append(
            render_grid(policy, out_dir / f"{stem}_grid.mp4", grid, seed, size, max_steps)
        )
    return written


def distinct_episodes(policy: Policy, asked: int) -> int:
    """How many different episodes ``asked`` deterministic ones give: one on a fixed goal
    (same start, same goal, same actions every time), ``asked`` on random goals."""
    return 1 if policy.env.get("goal") == "fixed" else asked


def render_grid(
    policy: Policy,
    path,
    episodes: int = 16,
    seed: int = EVAL_SEED,
    size=(320, 240),
    max_steps: int | None = None,
) -> Path:
    """One video of ``episodes`` parallel MJX episodes, tiled (tiles of half ``size``)."""
    traces = mjx_traces(policy, episodes, seed, max_steps)
    renderer = MujocoRenderer(size[0] // 2, size[1] // 2)
    try:
        videos = [render_trace(renderer, trace) for trace in traces]
    finally:
        renderer.close()
    return write_video(path, tile(videos, cols=int(np.ceil(np.sqrt(episodes)))))


def render_replay(log_path, out_dir, policy_path=None, size=(320, 240)) -> list[Path]:
    """A robot log replayed in MuJoCo; with a policy, side by side with its simulated twin
    (the same policy from the reset pose towards the log's goal on the MuJoCo C env)."""
    log = read_log(log_path)
    traces = [log]
    if policy_path is not None:
        policy = load_policy(policy_path)
        traces += gym_traces(policy, [log.goal], "mujoco")
        traces[-1] = replace(traces[-1], label="simulation")
    renderer = MujocoRenderer(*size)
    try:
        videos = [render_trace(renderer, trace) for trace in traces]
    finally:
        renderer.close()
    frames = tile(videos, cols=len(videos))
    stem = Path(log_path).stem + ("_vs_sim" if policy_path is not None else "_replay")
    return [write_video(Path(out_dir) / f"{stem}{suffix}", frames) for suffix in (".mp4", ".gif")]


def render(
    *,
    run: str | None = None,
    policy: Path | None = None,
    runs_dir: Path = Path("runs"),
    seed: int = 0,
    episodes: int = 4,
    goal_seed: int = 0,
    backend: str = "mujoco",
    grid: int = 0,
    replay: Path | None = None,
    out: Path | None = None,
    gif: bool = True,
) -> list[Path]:
    """``mjx-reach render``: episode videos of run ``run``'s seed ``seed`` policy (or of the file
    ``policy``), or a replay of a robot log; written to ``out`` (default ``render/`` in the run,
    else beside the file); the paths written."""
    if run is not None:  # it writes runs/<RUN>/render/
        run_path(runs_dir, run)
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if policy is None and run:
        policy = runs_dir / run / f"seed_{seed}" / "policy.npz"
    if policy is None and replay is None:
        raise ConfigError("pass --run NAME, --policy FILE or --replay LOG.csv")
    if out is None:
        out = runs_dir / run / "render" if run else Path(replay or policy).parent / "render"
    if replay is not None:
        return render_replay(replay, out, policy)
    distinct = distinct_episodes(load_policy(policy), episodes)
    if distinct < episodes:
        print(
            f"note: {policy} is a fixed-goal policy: its {episodes} deterministic "
            f"episodes are one episode {episodes} times (same start, goal and actions), "
            f"so 1 distinct episode is rendered"
        )
    return render_policy(policy, out, episodes, goal_seed, backend, grid, gif=gif)


def view(policy_path, episodes: int = 10, seed: int = EVAL_SEED) -> None:
    """Play deterministic MuJoCo C rollouts of a policy in the interactive viewer at the control
    rate (a new goal each episode, the trail drawn in ``user_scn``); close the window to stop."""
    import mujoco.viewer

    policy = load_policy(policy_path)
    model = scene_model()
    data = mujoco.MjData(model)
    dt = float(policy.env.get("ctrl_dt", widowx.CONTROL_DT))
    with mujoco.viewer.launch_passive(model, data) as viewer:
        for goal in policy_goals(policy, episodes, seed):
            (trace,) = gym_traces(policy, [goal], "mujoco")
            for t in range(len(trace.ee)):
                if not viewer.is_running():
                    return
                set_pose(model, data, trace.joints[t], trace.goal)
                with viewer.lock():
                    viewer.user_scn.ngeom = 0
                    add_trail(viewer.user_scn, trace.ee[: t + 1])
                viewer.sync()
                time.sleep(dt)
