"""Tolerances that follow from the arithmetic: a rigorous bound on how far a float32 forward pass
of an exported MLP policy may lie from ``Policy.act``'s float64 one.

A parity test that compares float32 JAX (or torch) actions with the NumPy float64 forward pass
cannot use a fixed ``atol``: the float32 error grows with the layer widths and the magnitudes of
inputs and weights, and the summation order of a matmul (thread count, kernel library, batch
size: the CPU model decides) moves the result within that error. ``forward_error_bound`` gives,
per action element, the standard running-error bound (Higham, *Accuracy and Stability of
Numerical Algorithms*, ch. 3) for any summation order:

* rounding the observation (and the policy's weights and statistics) to float32: ``u|v|``;
  where the layout reads a dict as ``goal_base`` (``dict_base``), the float32 turn of each goal
  vector ``(c x + s y, c y - s x, z)`` too: the rounded angle, cos and sin, the products and
  the sum, ``(|x| + |y|)(γ_{E+3} + u|θ1|)`` (and, for the offset, the subtraction before it);
* normalization ``clip((x - mean) / sqrt(var + eps))``: the subtraction, the scale's relative
  error (sqrt or rsqrt, add, divide) and the clip (1-Lipschitz);
* each dense layer ``y = x W + b`` with fan-in ``n``: the propagated input error ``e |W|`` plus
  ``γ_{n+1} (|x| |W| + |b|)``, ``γ_k = k u / (1 - k u)`` (any order of the ``n`` products, the
  ``n - 1`` additions and the bias add, with or without FMA);
* each activation and the squash: the input error times the function's largest slope between
  the float32 and the exact input (mean value theorem) plus its evaluation error, at most
  ``ELEMENTARY_ULPS`` units of ``u`` relative to its value (tests/test_numerics.py measures
  this on the host);

with ``u = 2^-24`` for float32. The float64 side's own error (``u = 2^-53``) is bounded the same
way and added, so ``|float32 - float64| <= bound`` holds whatever either side's summation order.
"""

from __future__ import annotations

import numpy as np

from hardware.observation import READ_AS, policy_input
from hardware.policy import ACTIVATIONS, SQUASHES, Policy

U32 = 2.0**-24
U64 = 2.0**-53
ELEMENTARY_ULPS = 16
"""Assumed accuracy of tanh, elu (expm1), silu (exp) and rsqrt/sqrt in float32 and float64, in
units of ``u``, relative to the value: XLA's CPU approximations measure under 6, torch's and
NumPy's under 3 (see the test that checks it); 16 leaves room for other vector instruction sets."""
ABS_FLOOR = 2.0**-100
"""Absolute slack per stage for underflow, flush-to-zero and exp overflow in silu's far tail
(values below 1e-30), far under any error that matters here."""

SILU_SLOPE = 1.1
"""Largest slope of silu (1.0998 near x = 2.4); the other functions' slopes are taken locally."""
EXACT = {"relu", "identity", "clip"}
"""Functions that float arithmetic evaluates without rounding (max, min, pass-through)."""


def gamma(n: int, u: float) -> float:
    """``γ_n = n u / (1 - n u)``: the relative error bound of ``n`` chained roundings."""
    assert n * u < 1
    return n * u / (1 - n * u)


def forward_error_bound(
    policy: Policy, obs, *, normalized_in_float64: bool = False, sb3_unscale: bool = False
) -> np.ndarray:
    """Per-element bound on ``|float32 forward pass - policy.act(obs)|`` for raw ``obs``.

    The float32 side rounds the observation, weights and statistics to float32 and computes
    every step in float32, except with ``normalized_in_float64`` (SB3: ``VecNormalize`` works
    in float64, the network casts its result to float32). ``sb3_unscale`` adds SB3's
    ``unscale_action`` to a [-1, 1] box after a tanh squash: ``-1 + 0.5 (a + 1) 2``, three
    float32 operations of which two round, at most ``3u + 2u²`` for ``|a| <= 1``.
    """
    layout = policy.meta["obs_layout"]
    x = np.asarray(policy_input(layout, obs), dtype=np.float64)
    exact_bound = np.abs(x)  # the raw observation is the exact input of both sides
    e32, e64 = U32 * exact_bound, np.zeros_like(x)
    if layout in READ_AS:
        e32 = e32 + _turn_error(obs, U32)
        e64 = e64 + _turn_error(obs, U64)
    norm = policy.meta["obs_norm"]
    if norm["enabled"]:
        x, exact_bound, e32, e64 = _normalize(policy, x, exact_bound, e32, e64)
        if normalized_in_float64:
            e32 = e64 + U32 * (np.abs(x) + ABS_FLOOR)
    activation = policy.meta["activation"]
    for i, (kernel, bias) in enumerate(policy.layers):
        x, exact_bound, e32, e64 = _dense(x, exact_bound, e32, e64, kernel, bias)
        name = activation if i < len(policy.layers) - 1 else policy.meta["squash"]
        table = ACTIVATIONS if i < len(policy.layers) - 1 else SQUASHES
        x, exact_bound, e32, e64 = _function(x, exact_bound, e32, e64, name, table[name])
    if sb3_unscale:
        assert policy.meta["squash"] == "tanh"
        e32 = e32 + 3 * U32 + 2 * U32**2
    np.testing.assert_array_equal(x, policy.act(obs))  # the float64 side is Policy.act itself
    return e32 + e64


def _turn_error(obs: dict, u: float) -> np.ndarray:
    """Bound on the error of ``goal_base`` built from a raw dict at unit roundoff ``u``, beyond
    rounding its 15 values: zero for the end effector and joints, the turn's for the goal and
    for the offset (whose subtraction rounds first, ``u(|ee| + |goal|)`` before any rounding)."""
    ee = np.abs(np.asarray(obs["achieved_goal"], np.float64))
    goal = np.abs(np.asarray(obs["desired_goal"], np.float64))
    theta1 = np.abs(np.asarray(obs["observation"], np.float64)[..., 3:4])
    offset = np.abs(np.asarray(obs["achieved_goal"], np.float64) - obs["desired_goal"])
    turn = gamma(ELEMENTARY_ULPS + 3, u) + u * theta1

    def turned(v, e):
        plane = (v[..., :1] + v[..., 1:2] + e[..., :1] + e[..., 1:2]) * turn
        return np.concatenate([plane + e[..., :1], plane + e[..., 1:2], e[..., 2:3]], axis=-1)

    zero = np.zeros_like(ee)
    offset_error = u * (ee + goal) * 2  # both inputs rounded, then the subtraction
    return np.concatenate(
        [
            zero,
            np.zeros_like(theta1).repeat(6, -1),
            turned(goal, zero),
            turned(offset, offset_error),
        ],
        axis=-1,
    )


def _normalize(policy, x, exact_bound, e32, e64):
    """``clip((x - mean) / sqrt(var + eps), ±clip)``; float32 also rounds mean, var, eps."""
    norm = policy.meta["obs_norm"]
    mean, var = policy.obs_mean, policy.obs_var
    scale = 1.0 / np.sqrt(var + norm["eps"])
    diff_bound = exact_bound + np.abs(mean)

    def error(e, u, rounded):
        # fl(x̂ - m̂) - (x - m): input and rounded-mean errors, then one rounding.
        diff_err = e + rounded * u * np.abs(mean)
        diff_err = diff_err + u * (diff_bound + diff_err)
        # scale: var and eps rounded (float32), the add, sqrt or rsqrt, then the divide/multiply.
        rel = gamma(ELEMENTARY_ULPS + 5, u)
        return scale * (diff_err + (diff_bound + diff_err) * rel) + rounded * u * norm["clip"]

    z = policy.normalize(x)
    e64 = error(e64, U64, 0) + ABS_FLOOR
    e32 = error(e32, U32, 1) + ABS_FLOOR
    exact_bound = np.minimum(np.abs(z) + e64, norm["clip"])
    return z, exact_bound, e32, e64


def _dense(x, exact_bound, e32, e64, kernel, bias):
    """``x W + b`` with fan-in ``n``: any summation order, ``γ_{n+1}`` per output."""
    n = kernel.shape[0]
    w, b = np.abs(kernel), np.abs(bias)

    def error(e, u, rounded):
        w_hat, b_hat = w * (1 + rounded * u), b * (1 + rounded * u)
        propagated = e @ w_hat + rounded * u * (exact_bound @ w + b)
        return propagated + gamma(n + 1, u) * ((exact_bound + e) @ w_hat + b_hat) + ABS_FLOOR

    y = x @ kernel + bias
    e64 = error(e64, U64, 0)
    e32 = error(e32, U32, 1)
    return y, np.abs(y) + e64, e32, e64


def slope_bound(name: str, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Largest ``|f'|`` of activation or squash ``name`` on ``[low, high]`` (elementwise): the
    local Lipschitz constant, which is small where tanh saturates or relu is off."""
    if name == "tanh":
        nearest = np.where((low <= 0) & (high >= 0), 0.0, np.minimum(np.abs(low), np.abs(high)))
        return 1.0 - np.tanh(nearest) ** 2 + 4 * U64
    if name == "relu":
        return (high > 0).astype(np.float64)
    if name == "elu":
        return np.where(high > 0, 1.0, np.exp(np.minimum(high, 0.0)) * (1 + 4 * U64))
    if name == "clip":
        return ((high > -1.0) & (low < 1.0)).astype(np.float64)
    if name == "identity":
        return np.ones_like(low)
    assert name in ("silu", "swish"), name
    return np.full_like(low, SILU_SLOPE)


def _function(x, exact_bound, e32, e64, name, fn):
    """An activation or squash: local-slope propagation plus its evaluation error. The exact
    input lies within ``e64`` of the float64 one, the float32 input within ``e32`` of the exact."""
    slope = slope_bound(name, x - e64 - e32, x + e64 + e32)
    ulps = 0 if name in EXACT else ELEMENTARY_ULPS
    y = fn(x)
    # |fn(x̂64)| <= |y| / (1 - ulps u64): the float64 value's own relative error.
    e64 = slope * e64 + ulps * U64 * np.abs(y) / (1 - ulps * U64) + ABS_FLOOR
    exact_bound = np.abs(y) + e64
    e32 = slope * e32 + ulps * U32 * (exact_bound + slope * e32) + ABS_FLOOR
    return y, exact_bound, e32, e64


def assert_forward_parity(actual, expected, bound, *, meaningful: float = 1e-2, err_msg=""):
    """``|actual - expected| <= bound`` everywhere, and the bound tight enough (below
    ``meaningful``) that a wrong layer, activation, squash or observation order, which moves
    actions by tenths, would still fail the check. Worst-case bounds exceed the errors seen by
    5 to 100 times (rounding errors rarely line up); that slack is what makes them hold on
    every CPU."""
    actual = np.asarray(actual, dtype=np.float64)
    assert actual.shape == expected.shape == bound.shape, (actual.shape, expected.shape)
    gap = np.abs(actual - expected)
    worst = np.unravel_index(np.argmax(gap / bound), gap.shape)
    assert np.all(gap <= bound), (
        f"{err_msg}: float32 and float64 forward passes differ by {gap[worst]:.3g} at {worst}, "
        f"more than the float32 error bound {bound[worst]:.3g} there"
    )
    assert bound.max() < meaningful, f"{err_msg}: the error bound {bound.max():.3g} is too loose"
