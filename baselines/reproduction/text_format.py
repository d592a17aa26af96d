"""Number and table formatting of ``report.md``: one spelling of every number."""

from __future__ import annotations

import math

from .configs import tonnes


def fmt(x: float | None) -> str:
    """4 significant digits; scientific notation outside [1e-3, 1e5); "n/a" for None or non-finite."""
    if x is None or not math.isfinite(x):
        return "n/a"
    a = abs(x)
    if a != 0 and (a >= 1e5 or a < 1e-3):
        return f"{x:.3e}"
    return f"{x:.4g}"


def table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)


def yes(b: bool) -> str:
    """"yes", or a bold "no" that stands out in a table."""
    return "yes" if b else "**no**"


def join(xs, formatter=None) -> str:
    """``xs`` formatted (by :func:`fmt` unless ``formatter``) and comma-separated."""
    return ", ".join((formatter or fmt)(x) for x in xs)


def kn(x: float) -> str:
    """A force [N] in kN with one decimal."""
    return f"{x / 1e3:.1f}"


def kw_list(powers, decimals: int = 1) -> str:
    """Powers [W] in kW, comma-separated, with ``decimals`` decimals."""
    return ", ".join(f"{p / 1e3:.{decimals}f}" for p in powers)


def payload_label(payload: float | str) -> str:
    """A payload (mass [kg] or payload key) as text, e.g. "3 t"."""
    return f"{tonnes(payload)} t"


def ratio_range(values, ref) -> str:
    """'a-b': the range of v / r over the items."""
    r = [v / p for v, p in zip(values, ref)]
    return f"{min(r):.2f}-{max(r):.2f}"


def pct_above(values, ref, decimals: int = 0) -> str:
    """'a to b %': the range of 100 (v / r - 1) over the items, signed, with ``decimals`` decimals."""
    d = [100.0 * (v / r - 1.0) for v, r in zip(values, ref)]
    return f"{min(d):+.{decimals}f} to {max(d):+.{decimals}f} %"
