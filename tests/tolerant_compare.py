"""Compare JSON values and rendered texts (markdown, CSV) whose numbers came from another process or machine.

Floats computed by numpy, torch or scipy may differ in their last bits between processes (thread counts,
allocation alignment) and between CPUs (SIMD dispatch, BLAS kernels), so two renderings of "the same"
result need not be byte-identical: every non-numeric part must match exactly, integers too, and each
number within a relative ``rtol``. A number printed with a decimal point may also differ by one unit in
its last printed digit (``0.123`` against ``0.124``): two values a hair apart can round either way.
"""
from __future__ import annotations

import math
import re

#: A decimal number as rendered: sign, digits, optional decimal part, optional exponent.
NUMBER = re.compile(r"([-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?)")


def _number_close(got: str, want: str, rtol: float) -> bool:
    if not any(c in want for c in ".eE"):
        return got == want  # integers (counts, steps, indices) are exact
    allowance = 0.0
    if "." in want:
        mantissa, _, exponent = want.lower().partition("e")
        allowance = 10.0 ** (int(exponent or 0) - len(mantissa.split(".")[1]))
    return abs(float(got) - float(want)) <= rtol * abs(float(want)) + allowance


def text_mismatches(got: str, want: str, rtol: float = 1e-6) -> list[str]:
    """The differences between two rendered texts beyond the tolerances, one line each (empty: a match)."""
    got_parts, want_parts = NUMBER.split(got), NUMBER.split(want)
    if len(got_parts) != len(want_parts):
        return [f"{len(got_parts) // 2} numbers instead of {len(want_parts) // 2}"]
    found = []
    for i, (g, w) in enumerate(zip(got_parts, want_parts)):
        if i % 2 == 0 and g != w:
            found.append(f"text {g[:60]!r} instead of {w[:60]!r}")
        elif i % 2 == 1 and not _number_close(g, w, rtol):
            found.append(f"{g} instead of {w} (after {want_parts[i - 1][-40:]!r})")
    return found


def json_mismatches(got, want, rtol: float, atol: float = 1e-12, where: str = "") -> list[str]:
    """The differences between two parsed JSON values: keys, types, strings, integers and booleans
    exactly, floats within ``rtol`` (relative) or ``atol``; one line each, naming where."""
    if isinstance(want, dict) and isinstance(got, dict):
        if list(got) != list(want):
            return [f"{where}: keys {sorted(got)} instead of {sorted(want)}"]
        return [m for key in want for m in json_mismatches(got[key], want[key], rtol, atol, f"{where}.{key}")]
    if isinstance(want, list) and isinstance(got, list):
        if len(got) != len(want):
            return [f"{where}: {len(got)} items instead of {len(want)}"]
        return [m for i, (g, w) in enumerate(zip(got, want))
                for m in json_mismatches(g, w, rtol, atol, f"{where}[{i}]")]
    if isinstance(want, float) and isinstance(got, (int, float)) and not isinstance(got, bool):
        same = math.isclose(got, want, rel_tol=rtol, abs_tol=atol) or (math.isnan(got) and math.isnan(want))
        return [] if same else [f"{where}: {got!r} != {want!r}"]
    return [] if type(got) is type(want) and got == want else [f"{where}: {got!r} != {want!r}"]
