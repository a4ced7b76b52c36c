"""Placeholder for ``tortoise demo`` (written with the foundation)."""

NAME = "demo"
HELP = "simulate a traverse and report on it"


def add_arguments(parser):
    parser.add_argument("--out", default="demo-out")


def run(args):
    raise ValueError("tortoise demo is not available yet")
