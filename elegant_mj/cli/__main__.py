"""`python -m elegant_mj.cli` is the `elegant-mj` command."""

from elegant_mj.cli.main import entry

entry()
