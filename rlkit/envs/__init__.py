"""Environments: ``make_env`` (Gymnasium ids and ``"dmc:<domain>-<task>"``), ``make_vec_env``, ``DMCEnv``.

``DMCEnv`` is loaded lazily so that importing ``rlkit.envs`` does not import dm_control/MuJoCo.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rlkit.envs import registration  # noqa: F401  (registers rlkit/Hammer-v0 and friends; imports no MuJoCo)
from rlkit.envs.factory import make_env
from rlkit.envs.vector import make_vec_env

if TYPE_CHECKING:
    from rlkit.envs.dmc import DMCEnv

__all__ = ["DMCEnv", "make_env", "make_vec_env"]


def __getattr__(name: str) -> Any:
    """Import ``DMCEnv`` on first access (PEP 562)."""
    if name == "DMCEnv":
        from rlkit.envs.dmc import DMCEnv

        return DMCEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
