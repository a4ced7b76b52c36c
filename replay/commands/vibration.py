"""Placeholder: `tortoise vibration` is being written (see the issues)."""

NAME = "vibration"
HELP = "(not yet available)"


def add_arguments(parser):
    pass


def run(args):
    raise ValueError("tortoise vibration is not available yet")
