"""What every scenario model shares: its base, its number types, its located errors.

A number is never a boolean and a boolean never a number, in every model; unknown
fields are errors everywhere; and a validator that finds a problem deeper than the
field it checks says where (:class:`LocatedError`), so that the report
(:mod:`umci.config.errors`) names the exact field and its line in the file.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field


def _not_a_flag(value: object) -> object:
    """Refuse a boolean where a number belongs: pydantic's lax mode takes ``true`` as 1.

    Only booleans: a number YAML reads as a string (``1e-6``, which YAML 1.1 does not
    take for a float) still converts, as it always has.
    """
    if isinstance(value, bool):
        raise ValueError("a number is needed here, not true or false")
    return value


#: Numbers are never booleans and booleans never numbers (a strict bool refuses ``1``
#: and ``"yes"``; YAML has already read yes and no as booleans).
NotAFlag = BeforeValidator(_not_a_flag)
Number = Annotated[float, NotAFlag]
PositiveFloat = Annotated[float, NotAFlag, Field(gt=0)]
NonNegativeFloat = Annotated[float, NotAFlag, Field(ge=0)]
Integer = Annotated[int, NotAFlag]
PositiveInt = Annotated[int, NotAFlag, Field(gt=0)]
Flag = Annotated[bool, Field(strict=True)]


class LocatedError(ValueError):
    """A problem found by a validator, with its place relative to the model validated.

    Pydantic reports a validator's ``ValueError`` at the model (or field) being
    validated; ``path`` goes on from there (``("address",)`` inside ``nodes[2]``), so
    that the report can name the exact field and find its line in the file.
    """

    def __init__(self, message: str, path: Sequence[str | int] = (), value: object = None):
        super().__init__(message)
        self.path = tuple(path)
        self.value = value


class Model(BaseModel):
    """Base of the scenario models: unknown fields are errors, loaded values immutable.

    ``extra="forbid"`` turns a misspelt key into an error instead of a silently
    ignored default; frozen models can be shared by every component of a runtime.
    Infinity and NaN are refused: no distance, rate or size can be either.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
