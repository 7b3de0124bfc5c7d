"""Observation and action adapters: how a Gymnasium environment's observations become
eq. 1's inputs and how TERL's [0, 1] outputs become its actions.

Shared by the public agent (:class:`terl.TERL`) and the plants the lanes drive
(:mod:`terl.engine.plants`), so that a lane of the ``gym`` plant and the agent driven by
hand see the same inputs and send the same actions."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .config import ConfigError

#: more features than this are refused (memory: E x J x D actor weights)
MAX_FEATURES = 2_000_000


def _finite_box_keys(space) -> list[str]:
    """The entries of a ``Dict`` space that are ``Box`` es with finite bounds, in key order."""
    return [
        k
        for k, s in space.spaces.items()
        if isinstance(s, spaces.Box) and np.all(np.isfinite(s.low)) and np.all(np.isfinite(s.high))
    ]


def observation_inputs(space, feature_range=None):
    """(spec, low, high): how observations become eq. 1's inputs (``"box"`` or the ``Dict``
    keys, see :func:`inputs_from_spec`) and the box of the grid.

    ``feature_range`` = (low, high) arrays over a flat ``Box`` observation (every
    entry) overrides the space's bounds.
    """
    if isinstance(space, spaces.Dict):
        if feature_range is not None:
            raise ConfigError(
                "feature_range is only for a Box observation space; for a Dict "
                "space pass a feature_map"
            )
        keys = _finite_box_keys(space)
        if not keys:
            raise ConfigError(
                f"the observation space {space} has no Box entry with finite "
                f"bounds to build eq. 1's grid on: pass a feature_map"
            )
        low = np.concatenate([np.asarray(space[k].low, float).ravel() for k in keys])
        high = np.concatenate([np.asarray(space[k].high, float).ravel() for k in keys])
        return keys, low, high
    if isinstance(space, spaces.Box):
        low, high = np.asarray(space.low, float).ravel(), np.asarray(space.high, float).ravel()
        if feature_range is not None:
            low, high = feature_range_arrays(
                feature_range, int(np.prod(space.shape)), "observation entry"
            )
        unbounded = np.flatnonzero(~(np.isfinite(low) & np.isfinite(high)))
        if unbounded.size:
            raise ConfigError(
                f"observation entries {unbounded.tolist()} have no finite bounds: "
                f"pass feature_range=(low, high) or a feature_map"
            )
        if np.any(high <= low):
            raise ConfigError(
                f"feature range low {low.tolist()} must lie below high "
                f"{high.tolist()} in every entry"
            )
        return "box", low, high
    raise ConfigError(
        f"observation space {space} is not supported: use a Box or a Dict of Boxes "
        f"(or pass a feature_map)"
    )


def feature_range_arrays(feature_range, n: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of a user's ``feature_range`` over ``n`` entries (each a ``what``), checked."""
    try:
        low, high = (np.asarray(x, float).ravel() for x in feature_range)
    except (TypeError, ValueError):
        raise ConfigError(
            f"feature_range = {feature_range!r} is not allowed: give (low, high), "
            f"two arrays of {n} numbers"
        ) from None
    if low.shape != (n,) or high.shape != (n,):
        raise ConfigError(
            f"feature_range needs two arrays of {n} entries (one per {what}); got "
            f"{low.shape[0]} and {high.shape[0]}"
        )
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ConfigError(
            f"feature_range low {low.tolist()} must be finite and below high "
            f"{high.tolist()} in every entry"
        )
    return low, high


def action_bounds(space) -> tuple[np.ndarray, np.ndarray]:
    """The affine map of TERL's [0, 1] outputs: (low, high) of a bounded Box."""
    if not isinstance(space, spaces.Box):
        raise ConfigError(
            f"action space {space} is not supported: TERL's actions are "
            f"continuous (a Box with finite bounds)"
        )
    low, high = np.asarray(space.low, float).ravel(), np.asarray(space.high, float).ravel()
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise ConfigError(
            f"action space {space} has infinite bounds: TERL maps its [0, 1] "
            f"outputs onto a bounded Box"
        )
    return low, high


def to_action_space(a, low, high, shape) -> np.ndarray:
    """TERL's [0, 1] action ``a`` mapped affinely onto the Box [low, high] of ``shape``, in
    float64 (the precision the agent learns with; the environment casts it as it needs)."""
    return (low + a * (high - low)).reshape(shape)


def inputs_from_spec(spec, inputs):
    """obs -> eq. 1's input vector for a spec of :func:`observation_inputs` (``"box"`` or the
    ``Dict`` keys), ``"inputs"`` (the user's function) or ``"feature_map"`` (none)."""
    if spec == "feature_map":
        return None
    if spec == "inputs":
        return lambda obs: np.asarray(inputs(obs), float).ravel()
    if spec == "box":
        return lambda obs: np.asarray(obs, float).ravel()
    return lambda obs: np.concatenate([np.asarray(obs[k], float).ravel() for k in spec])
