"""Typer commands only: parse, load config, call the stage, print where outputs went."""
