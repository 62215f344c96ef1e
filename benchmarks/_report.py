"""The benchmarks' output: a line naming the machine, then a markdown table."""

from __future__ import annotations

from iscm_torchrl.provenance import machine
from iscm_torchrl.report import markdown_table


def print_table(context: str, header: list[str], rows: list[list[str]], numeric_from: int = 1) -> None:
    """Print the machine line (with ``context``) and a markdown table; columns from ``numeric_from`` on
    are right-aligned."""
    print(f"machine: {machine()}" + (f"; {context}" if context else ""))
    print("\n".join(markdown_table(header, rows, numeric_from=numeric_from)))
