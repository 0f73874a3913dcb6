"""A machine-independent fingerprint of a simulated dataset, compared with tolerances.

A SHA-256 of the float values holds only on the machine that wrote it: numpy's SIMD dispatch, OpenBLAS
kernels and libm round differently from one x86-64 CPU to the next. Measured here (AMD EPYC, numpy 2.4.6,
scipy 1.17.1): the ``tiny`` preset simulated with ``NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"
OPENBLAS_CORETYPE=Sandybridge`` differs from the default run in 312 of the 351 feather columns, by at most
1e-10 of the column's range (the accelerations, twice differentiated positions; orientations 2e-11), and the
JSON files in the 17th significant digit.

The fingerprint keeps, for every feather file, its row count and column names (compared exactly) and, for
every column, its mean, standard deviation, minimum, maximum and the values at five rows spread over the file
(compared within ``FEATHER_TOLERANCE`` of the column's range, 1e4 times the differences measured above);
the JSON files are compared key by key, numbers within a relative ``JSON_RTOL``. Any real change of the
simulation (a parameter, the seed, a random stream drawn in another order) moves these by far more: the
``unseen`` phones, which change only the phone readings, move every phone column (``test_phones``).

Write a reference: ``python tests/simulation_summary.py DATASET_ROOT OUT.json``.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from tolerant_compare import json_mismatches

#: Allowed difference of a column statistic or sampled value, as a fraction of the column's range.
FEATHER_TOLERANCE = 1e-6
#: Allowed relative difference of a number in a JSON file (measured differences: one unit in the last place).
JSON_RTOL = 1e-9
#: Per column, in this order.
STATISTICS = ("mean", "std", "min", "max")
#: Rows sampled per column, as fractions of the file (first, quartiles, last).
SAMPLED_AT = (0.0, 0.25, 0.5, 0.75, 1.0)


def _column_summary(values: np.ndarray) -> list[float]:
    rows = [round(f * (len(values) - 1)) for f in SAMPLED_AT]
    return [float(values.mean()), float(values.std()), float(values.min()), float(values.max()),
            *(float(values[r]) for r in rows)]


def summarize(root: Path) -> dict:
    """``{relative path: summary}`` for every file under ``root``: a feather file's ``rows``, ``columns``
    and per-column ``STATISTICS`` then ``SAMPLED_AT`` values, a JSON file's parsed content."""
    summary = {}
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        name = path.relative_to(root).as_posix()
        if path.suffix == ".feather":
            frame = pd.read_feather(path)
            summary[name] = {"rows": len(frame), "columns": {
                column: _column_summary(frame[column].to_numpy(np.float64)) for column in frame.columns}}
        else:
            summary[name] = json.loads(path.read_text())
    return summary


def mismatches(got: dict, want: dict) -> list[str]:
    """What differs between two :func:`summarize` results beyond the tolerances, one line per difference."""
    if list(got) != list(want):
        return [f"files {sorted(set(got) ^ set(want))} in one dataset only"]
    found = []
    for name, reference in want.items():
        if not name.endswith(".feather"):
            found += json_mismatches(got[name], reference, JSON_RTOL, where=name)
            continue
        if list(got[name]["columns"]) != list(reference["columns"]):
            found.append(f"{name}: columns {list(got[name]['columns'])} instead of {list(reference['columns'])}")
            continue
        if got[name]["rows"] != reference["rows"]:
            found.append(f"{name}: {got[name]['rows']} rows instead of {reference['rows']}")
        for column, expected in reference["columns"].items():
            actual = np.asarray(got[name]["columns"][column])
            expected = np.asarray(expected)
            span = expected[STATISTICS.index("max")] - expected[STATISTICS.index("min")]
            tolerance = FEATHER_TOLERANCE * span + 1e-13 * np.abs(expected).max()  # floor: constant columns
            worst = np.abs(actual - expected).max()
            if worst > tolerance:
                found.append(f"{name} {column}: differs by {worst:.3g} (tolerance {tolerance:.3g})")
    return found


if __name__ == "__main__":
    dataset, out = map(Path, sys.argv[1:3])
    out.write_text(json.dumps(summarize(dataset), indent=1) + "\n")
