"""Lengths with units: ``parse_length('0.1um')`` and the unit table the readers and exports share.

The lowest layer of ``granular_fw.aggregates`` (no import from the package): the Aggregate container, the
radii readers, the H5MD reader and the exports all parse lengths through it.
"""

from __future__ import annotations

import math
import re
from decimal import Decimal

import numpy as np

__all__ = ["parse_length", "to_metres", "LENGTH_UNITS"]

#: decimal exponent of each unit in metres (1 unit = 10**exp m), for :func:`parse_length` and file reading
LENGTH_UNITS = {
    "m": 0,
    "cm": -2,
    "mm": -3,
    "um": -6,
    "\u00b5m": -6,  # micro sign
    "\u03bcm": -6,  # greek mu
    "micron": -6,
    "nm": -9,
    "a": -10,
    "\u00e5": -10,
    "angstrom": -10,
    "pm": -12,
    "fm": -15,
}

_NUMBER_UNIT = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([^\d\s.+-][^\s]*)?\s*$")


def _unit_exponent(unit: str) -> int:
    key = unit.strip()
    try:
        return LENGTH_UNITS[key] if key in LENGTH_UNITS else LENGTH_UNITS[key.lower()]
    except KeyError:
        raise ValueError(
            f"unknown length unit {unit!r}; use one of m, cm, mm, um (or \u00b5m), nm, A (angstrom), pm, fm"
        ) from None


def to_metres(values, unit: str):
    """Convert ``values`` given in ``unit`` ("" means metres) to metres, dividing by an exact power of ten."""
    exp = _unit_exponent(unit) if unit else 0
    return values / 10.0 ** (-exp) if exp < 0 else values * 10.0**exp


def parse_length(text) -> float:
    """Parse a length such as ``'0.1um'``, ``'100 nm'``, ``'1e-7'`` (bare numbers are metres) or ``'0.1µm'``.

    Returns metres as a float. Raises ``ValueError`` naming the text for anything else (including nan/inf).
    """
    if isinstance(text, (int, float, np.integer, np.floating)) and not isinstance(text, bool):
        value = float(text)
    else:
        if not isinstance(text, str):
            raise ValueError(f"cannot parse a length from {text!r}")
        m = _NUMBER_UNIT.match(text)
        if m is None:
            raise ValueError(f"cannot parse a length from {text!r}; expected e.g. '0.1um', '100nm' or '1e-7' (metres)")
        # exact decimal scaling, one rounding: '100nm' gives exactly the double nearest 1e-7
        value = float(Decimal(m.group(1)).scaleb(_unit_exponent(m.group(2)) if m.group(2) else 0))
    if not math.isfinite(value):
        raise ValueError(f"length must be finite, got {text!r}")
    return value
