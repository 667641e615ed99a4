"""Run names are names: nothing a user types as ``--run`` (or ``--study``) makes mjx-reach
create, write or delete anything outside the runs root, and ``--overwrite`` deletes only a run
this project made. Every case is refused before anything is created."""

from __future__ import annotations

import pytest

from mjx_reach import rundir
from train.cli import main

BAD_NAMES = [
    ".",
    "..",
    "../x",
    "../../etc",
    "x/..",
    "a/b",
    "/tmp/elsewhere",
    "",
    ".hidden",
    "x" * (rundir.MAX_NAME + 1),
    "nul\0byte",
    "new\nline",
    "space name",
    "\uff52\uff55\uff4e",  # fullwidth "run"
    "run\u2215x",  # division slash, looks like '/'
    "run\u200b",  # zero-width space
    "r\u0430n",  # Cyrillic a
    "~",
]


def _tree(root) -> dict:
    """Every path under ``root`` with its bytes (directories: None), to compare before/after."""
    return {
        str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes())
        for p in sorted(root.rglob("*"))
    }


@pytest.fixture
def world(tmp_path):
    """A runs root holding a marked run, beside project files that must survive anything."""
    runs = tmp_path / "runs"
    other = runs / "other_run"
    other.mkdir(parents=True)
    rundir.mark(other)
    (other / "summary.json").write_text("{}")
    (tmp_path / "project.txt").write_text("the project root")
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "data.txt").write_text("a foreign file tree")
    return tmp_path


def _refused(capsys, argv, words) -> str:
    assert main(argv) == 2, argv
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "error: " in lines[0] and "Traceback" not in out + err, err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert len(lines[0]) < 400  # a long name is quoted by its prefix only
    return lines[0]


@pytest.mark.parametrize("name", BAD_NAMES, ids=[repr(n)[:30] for n in BAD_NAMES])
@pytest.mark.parametrize("mode", ["new", "overwrite", "resume"])
def test_a_bad_run_name_is_refused_before_anything_is_made(world, capsys, monkeypatch, name, mode):
    monkeypatch.chdir(world / "runs")  # "." and ".." would be the runs root and the project
    before = _tree(world)
    argv = ["train", "--run", name, "--runs-dir", str(world / "runs"), "--steps", "256"]
    argv += {"new": [], "overwrite": ["--overwrite"], "resume": ["--resume"]}[mode]
    if mode == "resume":
        argv.remove("--steps")
        argv.remove("256")
    _refused(capsys, argv, ["is not a name", "one path component"])
    assert _tree(world) == before


@pytest.mark.parametrize("name", ["..", "../elsewhere", "a/b", ""])
def test_eval_render_and_tune_refuse_a_bad_name(world, capsys, monkeypatch, name):
    monkeypatch.chdir(world)
    before = _tree(world)
    runs = str(world / "runs")
    _refused(capsys, ["eval", "--run", name, "--runs-dir", runs], ["is not a name"])
    _refused(capsys, ["render", "--run", name, "--runs-dir", runs], ["is not a name"])
    _refused(capsys, ["tune", "--study", name, "--trials", "1"], ["--study", "is not a name"])
    assert _tree(world) == before


def test_a_run_directory_linked_out_of_the_root_is_refused(world, capsys):
    outside = world / "elsewhere"
    rundir.mark(outside)  # even one that looks like a run
    (world / "runs" / "link").symlink_to(outside, target_is_directory=True)
    before = _tree(outside)
    runs = str(world / "runs")
    for argv in (
        ["train", "--run", "link", "--runs-dir", runs, "--overwrite"],
        ["train", "--run", "link", "--runs-dir", runs, "--resume"],
        ["eval", "--run", "link", "--runs-dir", runs],
    ):
        _refused(capsys, argv, ["symbolic link", "elsewhere"])
    assert _tree(outside) == before


def test_overwrite_deletes_only_a_marked_run(world, capsys):
    """A directory without the run marker is not deleted, however it got under the root."""
    plain = world / "runs" / "notes"
    plain.mkdir()
    (plain / "keep.txt").write_text("mine")
    argv = ["train", "--run", "notes", "--runs-dir", str(world / "runs"), "--overwrite"]
    _refused(capsys, argv, ["--overwrite refuses to delete", "no .mjx-reach-run"])
    assert (plain / "keep.txt").read_text() == "mine"


def test_clear_says_what_it_deletes_and_keeps_the_lock(world, capsys):
    run = world / "runs" / "other_run"
    (run / "seed_0").mkdir()
    (run / "seed_0" / "curve.csv").write_text("env_steps\n1\n")
    (run / "seed_0" / "out").symlink_to(world / "elsewhere", target_is_directory=True)
    with rundir.writer(run):
        rundir.clear(run)
        assert [p.name for p in run.iterdir()] == [rundir.LOCK]
    out = capsys.readouterr().out
    assert f"--overwrite: deleting the run in {run} (3 files" in out
    assert (world / "elsewhere" / "data.txt").read_text() == "a foreign file tree"  # link only


@pytest.mark.parametrize("name", ["ppo_env1", "run-2.v3", "A", "x" * rundir.MAX_NAME, "_a"])
def test_good_names_pass(name):
    assert rundir.check_name(name) == name


def test_latest_resolves_to_the_run_it_links_and_is_no_name_for_a_new_run(tmp_path, capsys):
    """``--run latest`` (eval, render, resume) is the run the link names, inside the root; a
    link to a path out of the root is refused, and a new run may not be called ``latest``."""
    runs = tmp_path / "runs"
    (runs / "a").mkdir(parents=True)
    (runs / "latest").symlink_to("a", target_is_directory=True)
    assert rundir.run_path(runs, "latest") == runs / "a"
    (runs / "latest").unlink()
    (runs / "latest").symlink_to(tmp_path, target_is_directory=True)
    with pytest.raises(rundir.ConfigError, match="not a name"):
        rundir.run_path(runs, "latest")
    before = _tree(tmp_path)
    argv = ["train", "--algo", "ppo", "--run", "latest", "--runs-dir", str(runs), "--steps", "1"]
    assert main(argv) == 2
    assert "--run latest names the run trained last" in capsys.readouterr().err
    assert _tree(tmp_path) == before
