"""The sensor-node protocol as a DBC file (``firmware_proto/ards_node.dbc``), for any node id.

The DBC describes node 1; identifiers are ``function << 7 | node_id`` (PROTOCOL.md), so the file
for node N is the same with its identifiers renumbered. tests/test_dbc.py checks the DBC against
``vectors/frames.txt`` and the Python twin with cantools, field by field.
"""

from __future__ import annotations

import re
from pathlib import Path

from ards.proto import NODE_ID_MAX

_ID_LINE = re.compile(r"^(BO_ |CM_ BO_ |CM_ SG_ |VAL_ )(\d+)\b", re.MULTILINE)
SHIPPED_NODE = 1


def shipped_dbc() -> Path:
    """The DBC in the source tree (an editable install, as `make build` makes)."""
    p = Path(__file__).resolve().parents[2] / "firmware_proto" / "ards_node.dbc"
    if not p.is_file():
        raise FileNotFoundError(f"{p}: the DBC is in the source tree's firmware_proto/")
    return p


def dbc_text(node_id: int = SHIPPED_NODE) -> str:
    if not 1 <= node_id <= NODE_ID_MAX:
        raise ValueError(f"node id {node_id} outside 1..{NODE_ID_MAX}")
    text = shipped_dbc().read_text()

    def renumber(m: re.Match[str]) -> str:
        ident = int(m.group(2))
        function, node = ident >> 7, ident & 0x7F
        return f"{m.group(1)}{function << 7 | (node and node_id)}"  # node 0 (COMMAND_ALL) stays

    text = _ID_LINE.sub(renumber, text)
    return text.replace("for node id 1.", f"for node id {node_id}.")
