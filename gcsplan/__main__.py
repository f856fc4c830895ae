"""``python -m gcsplan``: the command line."""

from .cli import run

run()
