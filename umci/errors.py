"""The error types of UMCI's boundaries.

Each boundary raises one type, so that a caller can tell "the input was bad" from
"the program is broken": untrusted bytes raise :class:`DecodeError`, values that a
wire format cannot carry raise :class:`EncodeError`, and a bad scenario file raises
:class:`ConfigError`. All three are ``ValueError``\\ s.
"""

from __future__ import annotations


class UmciError(Exception):
    """Base of every error UMCI raises on purpose."""


class DecodeError(UmciError, ValueError):
    """Bytes that do not decode: the message names the field and the byte offset."""

    def __init__(self, message: str, *, field: str | None = None, offset: int | None = None):
        where = []
        if field is not None:
            where.append(field)
        if offset is not None:
            where.append(f"byte {offset}")
        super().__init__(f"{': '.join(where)}: {message}" if where else message)
        self.field = field
        self.offset = offset


class EncodeError(UmciError, ValueError):
    """A value that the wire format cannot carry (out of range, wrong type)."""

    def __init__(self, message: str, *, field: str | None = None):
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field


class ConfigError(UmciError, ValueError):
    """A scenario that cannot be used; ``str()`` is one readable line per problem."""
