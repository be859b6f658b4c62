"""`python -m elegant_mj` is the `elegant-mj` command."""

from elegant_mj.cli.main import main

raise SystemExit(main())
