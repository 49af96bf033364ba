"""`python -m rlkit ...` is the same as the `rlkit` console command."""

from rlkit.cli import main

raise SystemExit(main())
