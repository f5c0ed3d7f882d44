"""The protocol specification shows the field tables as declared in the code."""

from __future__ import annotations

from pathlib import Path

from umci.stack.spec import render_markdown

ROOT = Path(__file__).resolve().parent.parent


def test_protocol_doc_has_the_declared_field_tables() -> None:
    doc = (ROOT / "docs" / "protocol.md").read_text()
    embedded = doc.split("<!-- layouts:begin -->\n", 1)[1].split("<!-- layouts:end -->", 1)[0]
    assert embedded == render_markdown(), "regenerate with: umci frame layouts"
