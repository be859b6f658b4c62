"""`python -m elegant_mj` is the `elegant-mj` command."""

from elegant_mj.entry import main

main()
