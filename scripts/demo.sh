#!/usr/bin/env bash
# The main job behind `make demo`: one full simulated drilling trial with a report.
# Until `ards trial` exists, it runs the largest end-to-end path that exists and says what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
ARDS=.venv/bin/ards
if $ARDS trial --help >/dev/null 2>&1; then
  exec $ARDS trial "$@"
fi
echo "== ards trial is not built yet; running what exists end to end =="
$ARDS doctor || true
$ARDS lcm-check
echo
echo "Not built yet: the simulated trial (ards trial). See the open issues."
