"""Bad user input, table-driven: each case ends in one clear line naming the key, not a traceback.

``mjx-reach train/tune/eval`` run in-process (``train.cli.main``); every case must fail while the
configs are read, before anything is compiled or written. ``mjx_reach.make`` and
``gymnasium.make`` raise ``ConfigError`` naming the option.
"""

from __future__ import annotations

import gymnasium
import pytest

import mjx_reach
from mjx_reach.errors import ConfigError
from train import cli

ENV1 = "WidowxReach-Fixed-v0"
ENV2 = "WidowxReach-Random-v0"


def _set(algo: str, *items: str) -> list[str]:
    return ["--algo", algo, *[a for item in items for a in ("--set", item)]]


# (train arguments, words the one-line error must contain)
TRAIN = [
    (["--num-envs", "0"], ["num_envs=0", ">= 1", "the command line"]),
    (_set("ppo", "num_envs=0"), ["num_envs=0", ">= 1", "--set"]),
    (_set("sac", "num_envs=0"), ["num_envs=0", ">= 1"]),
    (_set("ppo", "minibatches=0"), ["minibatches=0", ">= 1"]),
    (_set("ppo", "minibatches=3"), ["minibatches=3", "must divide", "num_envs*rollout_len"]),
    (_set("ppo", "rollout_len=0"), ["rollout_len=0"]),
    (_set("ppo", "epochs=-1"), ["epochs=-1"]),
    (_set("ppo", "updates_per_chunk=0"), ["updates_per_chunk=0"]),
    (_set("acktr", "inverse_every=3"), ["inverse_every=3 must divide updates_per_chunk=10"]),
    (_set("ppo", "checkpoint_interval_s=-1"), ["checkpoint_interval_s=-1"]),
    (_set("ppo", "checkpoint_every=0"), ["checkpoint_every=0"]),
    (_set("ppo", "activation=foo"), ["activation='foo'", "tanh", "relu"]),
    (_set("ppo", "activation=rel"), ["activation='rel'", "did you mean 'relu'"]),
    (_set("ppo", "gamma=2"), ["gamma=2", "> 0 and <= 1"]),
    (_set("ppo", "gamma=0"), ["gamma=0", "> 0 and <= 1"]),
    (_set("sac", "gamma=1.5"), ["gamma=1.5"]),
    (_set("ppo", "clip_eps=-0.2"), ["clip_eps=-0.2", "> 0"]),
    (_set("ppo", "learning_rate=-0.001"), ["learning_rate=-0.001", "> 0"]),
    (_set("ppo", "learning_rate=.nan"), ["learning_rate=nan"]),
    (_set("ppo", "learning_rate=.inf"), ["learning_rate=inf"]),
    (_set("ppo", "learning_rate=fast"), ["learning_rate='fast'", "not a number"]),
    (_set("ppo", "hidden=[]"), ["hidden=[]", "non-empty"]),
    (_set("ppo", "hidden=[64,0]"), ["hidden=[64, 0]", ">= 1"]),
    (_set("ppo", "hidden=abc"), ["hidden", "whole numbers"]),
    (_set("ppo", "hidden=[64.5]"), ["hidden", "whole numbers"]),
    (_set("ppo", "lr_schedule=foo"), ["lr_schedule='foo'", "linear", "constant"]),
    (_set("ppo", "eval_episodes=0"), ["eval_episodes=0", ">= 1"]),
    (["--steps", "-5"], ["total_steps=-5", ">= 1"]),
    (["--steps", "0"], ["total_steps=0"]),
    (["--seeds", "0"], ["seeds=0", ">= 1"]),
    (["--seed", "-1"], ["seed=-1", ">= 0"]),
    (_set("ppo", "gae_lambda=1.5"), ["gae_lambda=1.5", "<= 1"]),
    (_set("ppo", "max_grad_norm=0"), ["max_grad_norm=0"]),
    (_set("ppo", "num_envs=2.5"), ["num_envs=2.5", "whole number"]),
    (_set("ppo", "num_envs=true"), ["num_envs=True", "whole number"]),
    (_set("ppo", "vf_coef=-1"), ["vf_coef=-1", ">= 0"]),
    (_set("ppo", "ent_coef=-0.1"), ["ent_coef=-0.1"]),
    (_set("ppo", "reward_scale=0"), ["reward_scale=0"]),
    (_set("ppo", "normalize_obs=maybe"), ["normalize_obs='maybe'", "true/false"]),
    (_set("sac", "tau=0"), ["tau=0", "> 0 and <= 1"]),
    (_set("sac", "tau=1.5"), ["tau=1.5"]),
    (_set("sac", "batch_size=0"), ["batch_size=0"]),
    (_set("sac", "num_envs=16", "buffer_size=8"), ["buffer_size=8", "num_envs=16"]),
    (_set("sac", "grad_steps=0"), ["grad_steps=0"]),
    (_set("td3", "grad_steps=4", "policy_delay=3"), ["policy_delay=3", "grad_steps=4"]),
    (_set("td3", "policy_delay=0"), ["policy_delay=0"]),
    (_set("sac", "actor_lr=0"), ["actor_lr=0", "> 0"]),
    (_set("sac", "critic_lr=-1"), ["critic_lr=-1"]),
    (_set("td3", "exploration_noise=-0.1"), ["exploration_noise=-0.1"]),
    (_set("sac", "exploration_noise=0.1"), ["sac does not read exploration_noise", "td3"]),
    (_set("td3", "alpha_lr=1e-3"), ["td3 does not read alpha_lr", "only sac, sac_her"]),
    (_set("ddpg", "init_alpha=1"), ["ddpg does not read init_alpha"]),
    (_set("sac", "her_k=4"), ["sac does not read her_k", "sac_her, td3_her", "--set"]),
    (_set("td3", "her_strategy=future"), ["td3 does not read her_strategy"]),
    (_set("sac", "noise_clip=0.5"), ["sac does not read noise_clip"]),
    (_set("ppo", "total_updates=5"), ["total_updates is not an option", "total_steps"]),
    (_set("sac", "noise_correlation=1"), ["noise_correlation=1", "< 1"]),
    (_set("sac_her", "her_strategy=past"), ["her_strategy='past'", "future"]),
    (_set("sac_her", "her_k=-1"), ["her_k=-1"]),
    (_set("sac", "learning_starts=-1"), ["learning_starts=-1"]),
    (_set("sac", "init_alpha=0"), ["init_alpha=0"]),
    (_set("sac", "n_critics=0"), ["n_critics=0"]),
    (_set("sac", "iterations_per_chunk=0"), ["iterations_per_chunk=0"]),
    (_set("ppo", "gama=0.9"), ["unknown key 'gama'", "did you mean 'gamma'", "--set"]),
    (_set("sac", "lerning_rate=1e-3"), ["unknown key 'lerning_rate'", "did you mean"]),
    (["--platform", "tpu"], ["platform='tpu'", "auto, cpu, gpu"]),
    (["--obs", "pixels"], ["obs='pixels'", "paper, goal, goal_base, dict"]),
    (_set("ppo", "sim_dt=0"), ["sim_dt=0", "> 0", "--set"]),
    (_set("ppo", "ctrl_dt=-0.1"), ["ctrl_dt=-0.1", "> 0"]),
    (_set("ppo", "sparse_threshold=-1"), ["sparse_threshold=-1", "> 0"]),
    (_set("ppo", "obs_noise=.nan"), ["obs_noise=nan"]),
    (_set("ppo", "fixed_goal=[0.1,0.2]"), ["fixed_goal=[0.1, 0.2]", "3 finite numbers"]),
    (_set("ppo", "episode_length=2.5"), ["episode_length=2.5", "whole number"]),
    (_set("ppo", "reward=dence"), ["reward='dence'", "did you mean 'dense'"]),
    (_set("ppo", "dynamics=torque"), ["dynamics='torque'", "kinematic, position"]),
    (_set("ppo", "termination=maybe"), ["termination='maybe'", "True or False"]),
    (_set("ppo", "action_scale=0"), ["action_scale=0", "<= 1"]),
    (_set("ppo", "latency=-1"), ["latency=-1", ">= 0"]),
    (_set("ppo", "rand_kp=0.2"), ["rand_kp", "dynamics='position'"]),
    (["--algo", "ppo2"], ["unknown algorithm 'ppo2'", "ppo"]),
    (["--env", "WidowxReach-Fixd-v0"], ["unknown env", "did you mean 'WidowxReach-Fixed-v0'"]),
    (["--set", "gamma"], ["--set expects key=value"]),
    (["--set", "gamma="], ["--set expects key=value"]),
    (_set("ppo", "algo=sac"), ["algo='sac'", "choose it with --algo"]),
    (["--set", "=0.9"], ["--set expects key=value"]),
    (["--set", "hidden=[64,"], ["--set 'hidden=[64,'", "not valid YAML"]),
    (["--set", "env_options={a"], ["not valid YAML"]),
]


@pytest.fixture
def run_cli(capsys, tmp_path):
    """``mjx-reach ARGS`` in-process: (exit code, stderr); asserts the one-line contract."""

    def run(args: list[str]) -> str:
        code = cli.main(args)
        out, err = capsys.readouterr()
        assert code == 2, (args, out, err)
        assert "Traceback" not in out + err
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and "error: " in lines[0], err
        return lines[0]

    return run


def _check(message: str, words: list[str]) -> None:
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"


@pytest.mark.parametrize(("args", "words"), TRAIN, ids=[" ".join(a) for a, _ in TRAIN])
def test_train_refuses_bad_input(run_cli, tmp_path, args, words):
    runs = tmp_path / "runs"
    message = run_cli(["train", *args, "--runs-dir", str(runs), "--run", "bad"])
    _check(message, words)
    assert not runs.exists(), "a refused run must leave nothing behind"


def _hparams(tmp_path, text: str) -> str:
    path = tmp_path / "my.yaml"
    path.write_text(text)
    return str(path)


HPARAMS = [
    (
        "default: {gamma: 0.9}\nWidowxReach-Fixed-v0: {lerning_rate: 0.01}\n",
        ["unknown key 'lerning_rate'", "did you mean 'learning_rate'", "my.yaml"],
    ),
    ("default: {gamma: 3}\n", ["gamma=3", "my.yaml"]),
    ("WidowxReach-Fixd-v0: {gamma: 0.9}\ndefault: {}\n", ["unknown section", "did you mean"]),
    ("gamma: 0.9\nnum_envs: -4\n", ["num_envs=-4", "my.yaml"]),
    ("[1, 2, 3]\n", ["must hold a mapping"]),
    ("default: [1, 2\n", ["not valid YAML"]),
    ("default: 5\n", ["section 'default'", "mapping"]),
    ("default: {sim_dt: -1}\n", ["sim_dt=-1", "my.yaml"]),
    ("default: {target_noise: 0.2}\n", ["ppo does not read target_noise", "my.yaml"]),
]


@pytest.mark.parametrize(("text", "words"), HPARAMS)
def test_train_refuses_a_bad_hparams_file(run_cli, tmp_path, text, words):
    path = _hparams(tmp_path, text)
    message = run_cli(["train", "--hparams", path, "--runs-dir", str(tmp_path / "runs")])
    _check(message, words)


def test_train_refuses_a_missing_hparams_file(run_cli, tmp_path):
    message = run_cli(["train", "--hparams", str(tmp_path / "none.yaml")])
    _check(message, ["no hyperparameter file", "none.yaml"])


# (tune arguments, words); a {tmp} in an argument is the test's temporary directory.
TUNE = [
    (["--storage", "foo"], ["--storage 'foo'", "not a database URL", "sqlite:///"]),
    (["--storage", ""], ["not a database URL"]),
    (["--storage", "sqlite://"], ["in-memory"]),
    (["--storage", "sqlite:///:memory:"], ["in-memory"]),
    (["--storage", "http://example.com/db"], ["unsupported database 'http'"]),
    (["--storage", "sqlite:/x.db"], ["not a database URL"]),
    (["--storage", "postgresql://"], ["names no host"]),
    (["--storage", "redis://localhost"], ["unsupported database 'redis'"]),
    (["--storage", "postgresq://u@h/db"], ["did you mean 'postgresql'"]),
    (["--storage", "mysql://u@localhost/db"], ["driver", "not installed"]),
    (["--storage", "sqlite:///{tmp}"], ["names a directory"]),
    (["--storage", "sqlite:////proc/1/new/study.db"], ["not writable"]),
    (["--storage", "sqlite:///{tmp}/garbage.db"], ["cannot open the study database"]),
    (["--trials", "0"], ["--trials 0", ">= 1"]),
    (["--workers", "0"], ["--workers 0"]),
    (["--batch", "0"], ["--batch 0"]),
    (["--steps", "-1"], ["--steps -1"]),
    (["--eval-episodes", "0"], ["--eval-episodes 0"]),
    (["--set", "gamma=2"], ["gamma=2", "--set"]),
    (["--set", "gama=0.9"], ["did you mean 'gamma'"]),
    (["--algo", "ppo2"], ["ppo2"]),
]


@pytest.mark.parametrize(("args", "words"), TUNE, ids=[" ".join(a) for a, _ in TUNE])
def test_tune_refuses_bad_input(run_cli, tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)  # the default SQLite study would go under runs/tune/ here
    (tmp_path / "garbage.db").write_bytes(b"not an SQLite database file " * 4)
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    _check(run_cli(["tune", *args]), words)


EVAL = [
    (["--run", "nope"], ["nope"]),
    (["--policy", "{tmp}/none.npz"], ["none.npz"]),
    (["--policy", "{tmp}/garbage.npz"], ["garbage.npz"]),
]


@pytest.mark.parametrize(("args", "words"), EVAL, ids=[" ".join(a) for a, _ in EVAL])
def test_eval_refuses_bad_input(run_cli, tmp_path, args, words):
    (tmp_path / "garbage.npz").write_bytes(b"not a policy file")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    _check(run_cli(["eval", *args, "--runs-dir", str(tmp_path)]), words)


# (make keyword options, words of the ConfigError)
MAKE = [
    ({"sim_dt": 0}, ["sim_dt=0", "> 0"]),
    ({"ctrl_dt": -0.1}, ["ctrl_dt=-0.1"]),
    ({"sparse_threshold": -1}, ["sparse_threshold=-1"]),
    ({"obs_noise": float("nan")}, ["obs_noise=nan"]),
    ({"obs_noise": -0.1}, ["obs_noise=-0.1", ">= 0"]),
    ({"fixed_goal": (0.1, 0.2)}, ["fixed_goal=[0.1, 0.2]", "3 finite numbers"]),
    ({"fixed_goal": (0.1, 0.2, float("inf"))}, ["fixed_goal"]),
    ({"fixed_goal": "abc"}, ["fixed_goal='abc'"]),
    ({"episode_length": 2.5}, ["episode_length=2.5", "whole number"]),
    ({"episode_length": 0}, ["episode_length=0", ">= 1"]),
    ({"episode_length": True}, ["episode_length=True"]),
    ({"reward": "dence"}, ["reward='dence'", "did you mean 'dense'"]),
    ({"obs": "gaol"}, ["obs='gaol'", "did you mean 'goal'"]),
    ({"dynamics": 3}, ["dynamics=3"]),
    ({"termination": "yes"}, ["termination='yes'", "True or False"]),
    ({"latency": 1.5}, ["latency=1.5", "whole number"]),
    ({"action_scale": 1.5}, ["action_scale=1.5", "<= 1"]),
    ({"rand_mass": 1.0, "dynamics": "position"}, ["rand_mass=1.0", "< 1"]),
    ({"obstacle_radius": 0}, ["obstacle_radius=0", "> 0"]),
    ({"dynamics": "position", "ctrl_dt": 0.001}, ["ctrl_dt=0.001", "sim_dt"]),
    ({"rewrd": "dense"}, ["unknown env option 'rewrd'", "did you mean 'reward'"]),
    ({"orientation": True, "obs": "dict"}, ["orientation"]),
]


@pytest.mark.parametrize(("options", "words"), MAKE, ids=[str(o) for o, _ in MAKE])
def test_make_refuses_bad_options(options, words):
    with pytest.raises(ConfigError) as error:
        mjx_reach.make(ENV2, **options)
    message = str(error.value)
    assert "\n" not in message
    _check(message, words)


def test_the_env_refuses_a_config_of_another_kind():
    from mjx_reach.reach import ReachEnv

    with pytest.raises(ConfigError, match="needs a ReachConfig, not dict"):
        ReachEnv({"goal": "fixed"})


def test_make_refuses_an_unknown_env():
    with pytest.raises(ConfigError, match="did you mean 'WidowxReach-Random-v0'"):
        mjx_reach.make("WidowxReach-Randm-v0")


GYM = [
    ({"sim_dt": 0}, ["sim_dt=0"]),
    ({"fixed_goal": [0.1, 0.2]}, ["fixed_goal"]),
    ({"rewrd": "dense"}, ["did you mean 'reward'"]),
    ({"backend": "pybulet"}, ["unknown backend 'pybulet'", "did you mean 'pybullet'"]),
    ({"episode_length": 2.5}, ["episode_length=2.5"]),
    ({"obs": "dict", "reward": "progress"}, ["dict layout", "progress"]),
]


@pytest.mark.parametrize(("options", "words"), GYM, ids=[str(o) for o, _ in GYM])
def test_gymnasium_make_refuses_bad_options(options, words):
    with pytest.raises(ConfigError) as error:
        gymnasium.make(f"mjx_reach/{ENV1}", **options)
    _check(str(error.value), words)


def _alias_bomb(levels: int = 9) -> str:
    """A YAML list of a few hundred characters that expands to 9**levels elements."""
    names = "abcdefghijklmnop"[:levels]
    items = [f"&{names[0]} [1,1,1,1,1,1,1,1,1]"]
    pairs = zip(names[:-1], names[1:], strict=True)
    items += [f"&{n} [" + ",".join([f"*{p}"] * 9) + "]" for p, n in pairs]
    return "[" + ",".join(items) + "]"


# (where the YAML goes, its text, words of the one-line error)
YAML = [
    ("set", _alias_bomb(), ["--set", "aliases (*a) are not accepted"]),
    ("hparams", f"default: {{hidden: {_alias_bomb()}}}\n", ["my.yaml", "aliases"]),
    ("config", f"run: {{seeds: {_alias_bomb()}}}\n", ["config.yaml", "aliases", "--overwrite"]),
    ("search", f"hidden: {{choices: {_alias_bomb()}}}\n", ["my.yaml", "aliases"]),
    ("hparams", "base: &b {gamma: 0.9}\ndefault: {<<: *b}\n", ["aliases (*b)"]),
    ("hparams", "default: {gamma: 0.9}\n" + "#" * (1 << 20), ["longer than 1,048,576"]),
    ("hparams", "[" * 5000 + "]" * 5000, ["my.yaml"]),
    ("hparams", "!!python/object/apply:os.system ['echo pwned']\n", ["not valid YAML"]),
    ("set", "!!python/name:os.system", ["not valid YAML"]),
    ("config", "run: !!python/object/apply:os.system ['echo pwned']\n", ["not valid YAML"]),
]


@pytest.mark.parametrize(("where", "text", "words"), YAML, ids=[f"{w}-{t[:9]}" for w, t, _ in YAML])
def test_user_yaml_is_bounded(run_cli, tmp_path, monkeypatch, where, text, words):
    """Aliases (an alias bomb of ~300 characters), oversized and deeply nested documents and
    Python tags end in one short line, wherever the YAML comes from."""
    monkeypatch.chdir(tmp_path)
    assert len(_alias_bomb()) < 320
    path = _hparams(tmp_path, text)
    args = {
        "set": ["train", "--set", f"hidden={text}", "--runs-dir", str(tmp_path / "runs")],
        "hparams": ["train", "--hparams", path, "--runs-dir", str(tmp_path / "runs")],
        "search": ["tune", "--algo", "sb3_a2c", "--search", path, "--trials", "1"],
        "config": ["train", "--resume", "--run", "r", "--runs-dir", str(tmp_path / "runs")],
    }[where]
    if where == "config":
        (tmp_path / "runs" / "r").mkdir(parents=True)
        (tmp_path / "runs" / "r" / "config.yaml").write_text(text)
    message = run_cli(args)
    _check(message, words)
    assert len(message) < 500  # a short prefix of the input at most


def test_a_long_value_is_quoted_by_its_prefix(run_cli):
    message = run_cli(["train", "--set", "learning_rate=" + "9" * 100 + "x" * 100_000])
    _check(message, ["learning_rate='999", "characters)", "not a number"])
    assert len(message) < 300


def test_help_and_readme_list_every_exit_code(capsys):
    from pathlib import Path

    for command in (["--help"], ["train", "--help"]):
        with pytest.raises(SystemExit):
            cli.main(command)
        epilog = capsys.readouterr().out.split("exit codes:")[1].splitlines()
        listed = [int(line.split()[0]) for line in epilog if line.strip()[:1].isdigit()]
        assert listed == sorted(cli.EXIT_CODES) and {0, 2, 3, 70, 74, 130} <= set(listed)
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    for code in cli.EXIT_CODES:
        assert f"\n| {code} | " in readme, code
