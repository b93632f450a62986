"""``python -m bcgail``."""

from bcgail.cli import main

raise SystemExit(main())
