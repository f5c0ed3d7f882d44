"""``python -m umci`` runs the ``umci`` command."""

from umci.cli import main

raise SystemExit(main())
