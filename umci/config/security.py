"""A scenario's ``security:`` block: frame authentication over the water, and its key.

Every UMCI frame of an authenticated swarm carries a truncated MAC and the low bits
of a per-sender counter (:mod:`umci.stack.frame_auth`). The scenario names the file
that holds the swarm's key, never the key: a scenario is shared, printed by ``umci
config show`` and committed, and a key in it would be a key for everyone who ever
read it. So a ``security:`` block that holds key material is refused, and the key
is read from ``key_file`` (relative to the scenario file) when the scenario is
loaded (:func:`umci.config.loading.load_scenario`).

One key per swarm: frames cross relays end to end, unchanged, so every node checks
them under the same key. A key per link would make each relay open and seal again,
so that a relay (and its key) could alter what it forwards; it is not offered.

The key file holds the key as hexadecimal text (whitespace ignored), readable by its
owner only, made by :func:`write_key_file` (``umci sim --secure`` writes a fresh one
for its run).
"""

from __future__ import annotations

import os
import secrets
import stat
import string
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, PrivateAttr, model_validator

from umci.config.fields import Model, NotAFlag
from umci.errors import ConfigError
from umci.stack.frame_auth import AuthParams

#: BLAKE2s takes keys of up to 32 bytes; below 16 a key is guessable.
KEY_MIN_BYTES = 16
KEY_MAX_BYTES = 32
#: The length :func:`new_key` draws.
KEY_BYTES = 32
#: The longest key file read (64 hex digits, with room for line breaks and spaces).
KEY_FILE_MAX_BYTES = 1024
#: Names under ``security:`` that would hold the key itself.
_KEY_MATERIAL = ("key", "key_hex", "secret", "psk", "password")


class Security(Model):
    """How the swarm's frames are authenticated (see the module)."""

    #: The file holding the swarm's key in hex, relative to the scenario file.
    key_file: str
    #: Bytes of the truncated MAC each frame carries.
    tag_bytes: Annotated[int, NotAFlag, Field(ge=2, le=16)] = 3
    #: Bytes of the sender's counter each frame carries (its low bits).
    counter_bytes: Annotated[int, NotAFlag, Field(ge=1, le=4)] = 1
    _key: bytes | None = PrivateAttr(default=None)

    @model_validator(mode="before")
    @classmethod
    def _no_key_material(cls, data: Any) -> Any:
        """A key in the scenario is refused with what to do instead, and so is a key
        per link (see the module)."""
        if isinstance(data, dict):
            for name in _KEY_MATERIAL:
                if name in data:
                    raise ValueError(
                        f"security.{name}: a scenario never holds the key itself; put the "
                        "key in a file (hex) and name it with key_file"
                    )
            if "links" in data:
                raise ValueError(
                    "security.links: one key per swarm only: frames cross relays end to end "
                    "under the swarm's key (a key per link would have every relay re-seal them)"
                )
        return data

    @property
    def key(self) -> bytes:
        """The key read from ``key_file`` when the scenario was loaded."""
        if self._key is None:
            raise ConfigError(
                f"security: the key of {self.key_file} was not read (load the scenario with "
                "load_scenario or parse_scenario)"
            )
        return self._key

    def auth_params(self) -> AuthParams:
        """The stack's parameters: the key, the tag and the counter's bytes."""
        return AuthParams(self.key, tag_bytes=self.tag_bytes, counter_bytes=self.counter_bytes)


def load_key(security: Security, base: Path) -> Security:
    """``security`` with its key read from ``key_file`` (relative to ``base``)."""
    path = Path(security.key_file)
    security._key = read_key_file(path if path.is_absolute() else base / path)
    return security


def read_key_file(path: Path) -> bytes:
    """The key in ``path`` (hex text); a :class:`ConfigError` saying what is wrong,
    and for a file that others than its owner may read (as ssh refuses such a key)."""
    try:
        with path.open("rb") as stream:
            mode = os.fstat(stream.fileno()).st_mode
            raw = stream.read(KEY_FILE_MAX_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(f"security.key_file {path}: no such key file") from None
    except OSError as exc:
        raise ConfigError(f"security.key_file {path}: cannot read: {exc.strerror}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(
            f"security.key_file {path}: mode {stat.S_IMODE(mode):o}, others may read the key "
            f"(chmod 600 {path})"
        )
    if len(raw) > KEY_FILE_MAX_BYTES:
        raise ConfigError(f"security.key_file {path}: more than {KEY_FILE_MAX_BYTES} bytes")
    text = "".join(raw.decode("ascii", errors="replace").split())
    if not text or any(c not in string.hexdigits for c in text) or len(text) % 2:
        raise ConfigError(
            f"security.key_file {path}: not a key in hex ({2 * KEY_MIN_BYTES}..."
            f"{2 * KEY_MAX_BYTES} hex digits)"
        )
    key = bytes.fromhex(text)
    if not KEY_MIN_BYTES <= len(key) <= KEY_MAX_BYTES:
        raise ConfigError(
            f"security.key_file {path}: a {len(key)}-byte key; a key has "
            f"{KEY_MIN_BYTES}..{KEY_MAX_BYTES} bytes"
        )
    return key


def new_key() -> bytes:
    """A fresh random key of :data:`KEY_BYTES`."""
    return secrets.token_bytes(KEY_BYTES)


def write_key_file(path: Path, key: bytes) -> None:
    """Write ``key`` to ``path`` in hex, readable by its owner only (never overwriting)."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise ConfigError(f"{path} exists: a key file is never overwritten") from None
    with os.fdopen(fd, "w") as out:
        out.write(key.hex() + "\n")
        out.flush()
        os.fsync(out.fileno())
