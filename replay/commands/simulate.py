"""Placeholder: `tortoise simulate` is being written (see the issues)."""

NAME = "simulate"
HELP = "(not yet available)"


def add_arguments(parser):
    pass


def run(args):
    raise ValueError("tortoise simulate is not available yet")
