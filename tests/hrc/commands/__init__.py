"""Tests of ``hrc.commands`` (the CLI's commands)."""
