"""Placeholder: `tortoise visual` is being written (see the issues)."""

NAME = "visual"
HELP = "(not yet available)"


def add_arguments(parser):
    pass


def run(args):
    raise ValueError("tortoise visual is not available yet")
