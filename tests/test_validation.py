"""The one validation language (``hardware.validation``): its rules and messages; every config
declares each constraint once, beside its field, and carries only what its algorithm reads."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
from dataclasses import dataclass

import jax
import pytest

from hardware import validation
from hardware.config import RobotConfig
from hardware.validation import (
    ANY,
    ConfigError,
    Rule,
    Together,
    at_least,
    between,
    fraction,
    one_of,
    option,
    validate,
)
from mjx_reach.task import ReachConfig
from train import algos, runner
from train.common import make_env
from train.config import RunConfig, bundled_obs, resolve
from train.sb3 import SB3Config


@dataclass
class Base:
    count: int = option(2, at_least(1))
    rate: float = option(0.5, fraction(low_open=True))
    widths: tuple[int, ...] = option((4,), Rule(low=1, nonempty=True))
    point: tuple[float, float, float] = option((0.0, 0.0, 0.0), Rule(size=3))
    mode: str = option("a", one_of("alpha", "beta", "a"))
    flag: bool = option(True)
    limit: float | None = option(None, Rule(low=0, optional=True))
    free: float = option(1.0)  # ANY: any finite number

    TOGETHER = (
        Together(
            ("count", "rate"),
            lambda c: None if c.count * c.rate <= 10 else f"count*rate={c.count * c.rate} > 10",
        ),
    )


@dataclass
class Child(Base):
    count: int = 3  # a new default keeps Base's rule


def _message(obj, **origin) -> str:
    with pytest.raises(ConfigError) as info:
        validate(obj, origin, "test config")
    return str(info.value)


@pytest.mark.parametrize(
    "change, words",
    [
        ({"count": 0}, ["count=0 in the test config", "a whole number >= 1"]),
        ({"count": True}, ["count=True", "whole number"]),
        ({"count": 2.5}, ["count=2.5", "whole number"]),
        ({"rate": 0.0}, ["rate=0.0", "> 0 and <= 1"]),
        ({"rate": math.nan}, ["rate=nan", "finite number > 0 and <= 1"]),
        ({"rate": "fast"}, ["rate='fast'", "finite number"]),
        ({"widths": ()}, ["widths=[]", "a non-empty list of whole numbers >= 1"]),
        ({"widths": (4, 0)}, ["widths=[4, 0]", ">= 1 (entry 1 is 0)"]),
        ({"point": (1.0, 2.0)}, ["point=[1.0, 2.0]", "a list of 3 finite numbers (2 entries)"]),
        ({"point": (1.0, 2.0, math.inf)}, ["(entry 2 is inf)"]),
        ({"point": "abc"}, ["point='abc'", "list of 3"]),
        ({"mode": "alpa"}, ["mode='alpa'", "one of alpha, beta, a", "did you mean 'alpha'"]),
        ({"mode": 3}, ["mode=3", "one of"]),
        ({"flag": "yes"}, ["flag='yes'", "True or False"]),
        ({"limit": -1.0}, ["limit=-1.0", ">= 0"]),
        ({"free": math.inf}, ["free=inf", "must be a finite number"]),
        ({"count": 20, "rate": 1.0}, ["count*rate=20.0 > 10 in the test config"]),
    ],
)
def test_a_bad_value_is_named_with_what_is_allowed(change, words):
    message = _message(dataclasses.replace(Base(), **change))
    for word in words:
        assert word in message, (word, message)


def test_the_error_names_the_key_and_where_it_came_from():
    with pytest.raises(ConfigError) as info:
        validate(Base(rate=2.0), {"rate": "my.yaml"}, "test config")
    assert info.value.key == "rate" and str(info.value).endswith("(from my.yaml)")
    with pytest.raises(ConfigError) as info:
        validate(Base(count=20, rate=1.0), {"rate": "--set"}, "test config")
    assert info.value.key == "count"
    assert str(info.value) == "count*rate=20.0 > 10 in the test config (from --set)"


def test_good_values_pass_and_none_only_where_optional():
    assert validate(Base()) == Base()
    assert validate(Base(limit=3.0, widths=[1, 2])).limit == 3.0
    assert "count=None" in _message(Base(count=None))


def test_a_subclass_default_keeps_the_parent_rule_and_names_map_to_user_names():
    assert validation.rule_for(Child, "count") == at_least(1)
    with pytest.raises(ConfigError, match=r"^section.count=0 is not allowed: section.count"):
        validate(Child(count=0), names={"count": "section.count"})


def test_rule_words():
    assert between(0, 1, low_open=True).allowed() == "> 0 and <= 1"
    assert at_least(2).allowed() == ">= 2"
    assert one_of("x", "y").allowed() == "one of x, y"
    assert ANY.allowed() == "" and ANY.admits(1e300) and not ANY.admits(math.nan)


def test_filled_fields_are_marked():
    @dataclass
    class Budgeted:
        steps: int = option(1, at_least(1))
        updates: int = option(0, at_least(0), filled="steps")

    assert validation.filled_fields(Budgeted) == {"updates": "steps"}


def test_one_config_error_class():
    import hardware.config
    import mjx_reach.errors
    import train.config

    assert (
        mjx_reach.errors.ConfigError
        is train.config.ConfigError
        is hardware.config.ConfigError
        is validation.ConfigError
    )


def _configs():
    jax_configs = [algos.trainer_class(name).Config for name in algos.jax_names()]
    return [RunConfig, ReachConfig, RobotConfig, SB3Config, *jax_configs]


@pytest.mark.parametrize("cls", _configs(), ids=lambda c: c.__name__)
def test_every_field_declares_a_rule(cls):
    """Each field says what it accepts beside it (``ANY`` says: any value of its type)."""
    assert validation.undeclared(cls) == []
    assert not hasattr(cls, "CHECKS")


TRAINER_MODULES = ("ppo", "a2c", "trpo", "acktr", "onpolicy", "offpolicy")


@pytest.mark.parametrize("module", TRAINER_MODULES)
def test_no_trainer_checks_its_fields_by_hand(module):
    """Field ranges and rules between fields are declared on the config, not raised in code:
    no ``raise`` in a trainer module reads a config field."""
    tree = ast.parse(inspect.getsource(__import__(f"train.{module}", fromlist=["_"])))
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and any(isinstance(n, ast.Raise) for n in node.body):
            assert not any(_reads_config(sub) for sub in ast.walk(node.test)), ast.unparse(node)


def _reads_config(node) -> bool:
    """Whether ``node`` is ``config.X``, ``cfg.X`` or ``self.cfg.X``."""
    if not isinstance(node, ast.Attribute):
        return False
    owner = node.value
    if isinstance(owner, ast.Name):
        return owner.id in ("config", "cfg")
    return isinstance(owner, ast.Attribute) and owner.attr == "cfg"


def _trainer(name: str):
    entry = algos.get(name)
    env = make_env(
        "WidowxReach-Random-v0" if name.endswith("_her") else "WidowxReach-Fixed-v0",
        {"obs": "dict" if name.endswith("_her") else "paper"},
    )
    tiny = {"num_envs": 2, "hidden": (4,)}
    if entry.family == algos.JAX_OFFPOLICY:
        tiny.update(buffer_size=64, batch_size=4, iterations_per_chunk=1, learning_starts=0)
    else:
        tiny.update(rollout_len=4, updates_per_chunk=1)
        tiny.update({"ppo": {"minibatches": 2}, "trpo": {"vf_minibatches": 2}}.get(name, {}))
        tiny.update({"acktr": {"inverse_every": 1}}.get(name, {}))
    cfg = entry.load().Config(**tiny).with_budget(1000)
    return entry.load()(env, cfg), cfg


@pytest.mark.parametrize("name", algos.jax_names())
def test_every_dynamic_knob_is_read_by_the_training_program(name):
    """Each hyperparameter a config passes to the compiled program (``DYNAMIC``) is an input
    the traced chunk uses: a knob the algorithm does not read would be a dead input."""
    trainer, cfg = _trainer(name)
    hyper = cfg.hyper()
    key = jax.random.PRNGKey(0)
    state = jax.eval_shape(trainer.init, key, hyper)
    unused = _unused_hyper(lambda h: trainer.init(key, h), hyper)
    unused &= _unused_hyper(lambda h: trainer.chunk(state, h), hyper)  # init or chunk reads it
    assert unused == set()


def _unused_hyper(fn, hyper) -> set[str]:
    """The keys of ``hyper`` whose input no equation of ``fn``'s jaxpr reads."""
    jaxpr = jax.make_jaxpr(fn)(hyper).jaxpr
    used = {id(v) for eqn in jaxpr.eqns for v in eqn.invars} | {id(v) for v in jaxpr.outvars}
    names = [jax.tree_util.keystr(path) for path, _ in jax.tree_util.tree_leaves_with_path(hyper)]
    return {n.strip("[]'") for n, v in zip(names, jaxpr.invars, strict=True) if id(v) not in used}


def test_resolve_refuses_a_knob_of_another_algorithm():
    run = RunConfig(algo="td3", platform="cpu")
    cls = algos.trainer_class("td3").Config
    with pytest.raises(ConfigError, match=r"td3 does not read alpha_lr \(in my.yaml\)"):
        resolve(cls, run, [("my.yaml", {"alpha_lr": 1e-3})], run.env, run.obs)
    with pytest.raises(ConfigError, match="total_updates is not an option"):
        resolve(
            algos.trainer_class("ppo").Config, RunConfig(), [{"total_updates": 3}], run.env, "paper"
        )


def test_sb3_configs_declare_a_rule_for_each_keyword_and_resolve():
    """SB3 keywords get their rule by SB3's name; the bundled files of every SB3 baseline
    resolve (off-policy SB3 classes have an ``n_steps`` that the rollout rule must not read)."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("sb3_contrib")
    for name in (n for n in algos.ALGOS if not algos.get(n).is_jax):
        cls = runner.config_class(name)
        assert validation.undeclared(cls) == [], name
        run = RunConfig(algo=name, platform="cpu")
        resolve(cls, run, [], run.env, bundled_obs(name, run.env))
    cls = runner.config_class("sb3_ppo")
    with pytest.raises(ConfigError, match=r"n_steps\*num_envs must be at least 2"):
        resolve(cls, RunConfig(algo="sb3_ppo"), [{"n_steps": 1, "num_envs": 1}], run.env, "paper")
