from __future__ import annotations

from ards.cli import main

main()
