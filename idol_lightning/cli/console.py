"""Console output with rich."""
from __future__ import annotations

from typing import Any, Mapping

from rich.console import Console
from rich.table import Table


def print_headline(title: str, values: Mapping[str, Any], console: Console | None = None) -> None:
    """Print ``values`` as a two-column table (floats to 4 significant digits)."""
    table = Table(title=title, show_header=False)
    for key, value in values.items():
        if isinstance(value, float):
            value = f"{value:.4g}"
        table.add_row(str(key), str(value))
    (console or Console()).print(table)
