"""The benchmarks' output: a line naming the machine, then a markdown table."""

from __future__ import annotations

from iscm_torchrl.study.tables import markdown_table
from iscm_torchrl.trainer.provenance import machine


def print_table(context: str, header: list[str], rows: list[list[str]], numeric_from: int = 1) -> None:
    """Print the machine line (with ``context``) and a markdown table; columns from ``numeric_from`` on
    are right-aligned."""
    print(f"machine: {machine()}" + (f"; {context}" if context else ""))
    print("\n".join(markdown_table(header, rows, numeric_from=numeric_from)))
