"""Error reports: pydantic's errors as ``FILE:LINE: PATH: MESSAGE (got VALUE)``.

A mistake in a scenario is reported for the person who wrote the file: one line per
problem, in pydantic's order, each with the line of the YAML it is on, the path of
the field (with the name of the node or link it belongs to), a message that speaks
of the scenario rather than of pydantic, and the value found.
"""

from __future__ import annotations

import difflib
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

from umci.config.fields import LocatedError
from umci.config.schema import Scenario
from umci.config.yaml_io import ScenarioLoader, show_value


def report(exc: ValidationError, data: dict[str, Any], text: str, source: str) -> str:
    """One line per problem, in pydantic's order, without repeats."""
    root = yaml.compose(text, Loader=ScenarioLoader)
    lines = [_report_line(error, data, root, source) for error in exc.errors()]
    return "\n".join(dict.fromkeys(lines))


def _report_line(error: ErrorDetails, data: object, root: yaml.Node | None, source: str) -> str:
    problem = error.get("ctx", {}).get("error")
    if isinstance(problem, LocatedError):
        loc: tuple[str | int, ...] = (*error["loc"], *problem.path)
        message, value, show = str(problem), problem.value, problem.value is not None
    else:
        loc = tuple(error["loc"])
        message, value, show = _message(error), error["input"], error["type"] != "missing"
    path = _format_path(loc, data)
    line = f"{source}:{_line_of(root, loc)}: " + (f"{path}: " if path else "") + message
    return f"{line} (got {show_value(value)})" if show else line


def _message(error: ErrorDetails) -> str:
    """Pydantic's message, reworded where it does not speak to a scenario's author."""
    if error["type"] == "missing":
        return "required field is missing"
    if error["type"] == "extra_forbidden":
        return "unknown field" + _suggestion(error["loc"])
    message = error["msg"]
    return message.removeprefix("Value error, ")


def _suggestion(loc: tuple[str | int, ...]) -> str:
    """``(did you mean 'address'?)`` or the list of fields the model has."""
    model = _model_at(loc[:-1])
    if model is None:
        return ""
    fields = list(model.model_fields)
    close = difflib.get_close_matches(str(loc[-1]), fields, n=1)
    if close:
        return f" (did you mean {close[0]!r}?)"
    return f" (the fields are {', '.join(fields)})"


def _model_at(loc: tuple[str | int, ...]) -> type[BaseModel] | None:
    """The model validating the value at ``loc``, following field annotations."""
    model: type[BaseModel] = Scenario
    parts = iter(loc)
    for part in parts:
        field = model.model_fields.get(str(part))
        if field is None:
            return None
        inner, keyed = _inner_model(field.annotation)
        if inner is None:
            return None
        if keyed:
            next(parts, None)  # the list index or the dict key after the field
        model = inner
    return model


def _inner_model(annotation: object) -> tuple[type[BaseModel] | None, bool]:
    """The model inside ``X``, ``X | None``, ``tuple[X, ...]`` or ``dict[str, X]``."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation, False
    origin = getattr(annotation, "__origin__", None)
    for arg in getattr(annotation, "__args__", ()):
        if isinstance(arg, type) and issubclass(arg, BaseModel):
            return arg, origin in (tuple, dict)
    return None, False


def _format_path(loc: tuple[str | int, ...], data: object) -> str:
    """``nodes[2] (rov3).address``: the node's or link's name helps find the entry."""
    text = ""
    here = data
    for part in loc:
        if isinstance(part, int):
            here = here[part] if isinstance(here, list) and 0 <= part < len(here) else None
            name = here.get("name") if isinstance(here, dict) else None
            text += f"[{part}]" + (f" ({name})" if isinstance(name, str) else "")
        else:
            here = here.get(part) if isinstance(here, dict) else None
            text += f".{part}" if text else part
    return text


def _line_of(root: yaml.Node | None, loc: tuple[str | int, ...]) -> int:
    """The line of the deepest part of ``loc`` found in the YAML (a key's own line)."""
    if root is None:
        return 1
    node = root
    line = root.start_mark.line + 1
    for part in loc:
        found = _child(node, part)
        if found is None:
            break
        line, node = found
    return line


def _child(node: yaml.Node, part: str | int) -> tuple[int, yaml.Node] | None:
    """The line and node of one step into a YAML mapping or sequence."""
    if isinstance(node, yaml.MappingNode) and isinstance(part, str):
        for key, value in node.value:
            if isinstance(key, yaml.ScalarNode) and key.value == part:
                return key.start_mark.line + 1, value
    if (
        isinstance(node, yaml.SequenceNode)
        and isinstance(part, int)
        and 0 <= part < len(node.value)
    ):
        item = node.value[part]
        return item.start_mark.line + 1, item
    return None
