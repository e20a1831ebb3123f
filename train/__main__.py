"""``python -m train ...`` runs the ``vision-guidance`` command line."""

from train.cli import main

raise SystemExit(main())
