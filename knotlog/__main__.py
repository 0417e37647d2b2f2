"""`python -m knotlog`: the `knotlog` program."""

from knotlog.cli import main

raise SystemExit(main())
