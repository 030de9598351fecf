"""How figures read in reports and log summaries: yes/no for booleans, J/kJ for energy, the limit once with
its bound. Shared by ground's mission reports and the logs' `info`, so a verdict reads the same in both."""

from __future__ import annotations

import math


def fmt_energy(joules: float) -> str:
    """Energy as people read it: J below 10 kJ, kJ above."""
    if not math.isfinite(joules):
        return f"{joules} J"
    return f"{joules / 1000:.2f} kJ" if abs(joules) >= 10e3 else f"{joules:.0f} J"


def fmt_value(value: float, unit: str) -> str:
    """A measured figure with its unit: yes/no for booleans, J/kJ for energy."""
    if unit == "bool":
        return "yes" if value else "no"
    if unit == "J":
        return fmt_energy(value)
    if not math.isfinite(value):
        return f"{value}{' ' + unit if unit else ''}"
    return f"{value:.4g}{' ' + unit if unit else ''}"


def fmt_limit(v: dict) -> str:
    """The limit once, with its bound: '<= 0.01 m', '>= 60 s', '> 50.00 kJ', '5 +- 0.05 m', 'yes'."""
    unit, limit, bound = v["unit"], v["limit"], v.get("bound", "<=")
    if unit == "bool":
        return "yes" if limit else "no"
    suffix = f" {unit}" if unit else ""
    if bound == "+-":
        return f"{limit:g} +- {v.get('tolerance', 0.0):g}{suffix}"
    shown = fmt_energy(limit) if unit == "J" else f"{limit:g}{suffix}"
    return f"{bound} {shown}" if bound in ("<=", ">=", ">") else shown
