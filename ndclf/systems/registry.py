"""Look up a system model by name: ``get_system("dubins" | "lunar_lander" | "drone")``."""

from __future__ import annotations

from typing import Callable

from ndclf.systems.base import ControlAffineSystem
from ndclf.systems.drone import drone
from ndclf.systems.dubins import dubins_car
from ndclf.systems.lunar_lander import lunar_lander

_FACTORIES: dict[str, Callable[[], ControlAffineSystem]] = {
    "dubins": dubins_car,
    "lunar_lander": lunar_lander,
    "drone": drone,
}

SYSTEM_NAMES: tuple[str, ...] = tuple(_FACTORIES)
"""The names :func:`get_system` knows, in the paper's order."""


def get_system(name: str) -> ControlAffineSystem:
    """A fresh instance of the system called ``name`` with its default (documented) parameters.

    Raises:
        KeyError: ``name`` is not one of :data:`SYSTEM_NAMES` (the message lists them).
    """
    try:
        factory = _FACTORIES[name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown system {name!r}; known systems: {', '.join(SYSTEM_NAMES)}") from None
    return factory()
