"""`python -m sim` / `beeline sim`: the command line (app) and its sensor options (sensors)."""

from .app import build_parser, config_from_args, main

__all__ = ["build_parser", "config_from_args", "main"]
