"""The README and the pages under docs/ that it links as its reference: the text whose commands and
snippets the command tests run (``tests/commands/test_commands.py``, ``tests/commands/test_readme_train.py``)."""

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
PAGES = ("docs/tasks.md", "docs/sound.md", "docs/training.md", "docs/study.md", "docs/agent.md")
# the README first, then its pages in the order it links them
TEXT = "\n".join([README, *((REPO / page).read_text() for page in PAGES)])
