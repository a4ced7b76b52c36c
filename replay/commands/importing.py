"""Placeholder: `tortoise import` is being written (see the issues)."""

NAME = "import"
HELP = "(not yet available)"


def add_arguments(parser):
    pass


def run(args):
    raise ValueError("tortoise import is not available yet")
