"""Scenario YAML, bounded: the loader, the dumper, and how a value is shown back.

A scenario is a page of YAML: the shipped ones are 1.9 and 4.2 KB, about 150 YAML
nodes, 4 levels deep, with no alias. A file from anyone must not cost more than a
page does, whatever it holds, so the loader refuses (one line, FILE:LINE) what no
scenario needs: a billion-laughs file of nested aliases (2 KB that expand to 10^8
nodes, which every later step -- validation, the error report -- would walk), a
nesting deep enough to exhaust the composer's recursion, an integer too long for
int() to convert in reasonable time, and a duplicated key (PyYAML lets the last one
win silently).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import yaml

from umci.errors import ConfigError

#: Largest scenario file: fifteen times the largest shipped one.
MAX_SCENARIO_BYTES = 64 * 1024
#: Most aliases (``*name``) in a file: enough to share a pose or a modem entry.
MAX_ALIASES = 32
#: Most YAML nodes once every alias is expanded (what validation walks): the largest
#: shipped scenario has about 150.
MAX_YAML_NODES = 10_000
#: Deepest nesting of mappings and sequences (a scenario needs 4).
MAX_YAML_DEPTH = 32
#: Longest integer, in characters: no field takes more than a few digits, and
#: int() on thousands of them is slow or refused.
MAX_INT_CHARS = 40

_MERGE_TAG = "tag:yaml.org,2002:merge"


def check_size(size: int, source: str) -> None:
    if size > MAX_SCENARIO_BYTES:
        raise ConfigError(
            f"{source}: larger than {MAX_SCENARIO_BYTES // 1024} KiB: a scenario file is a "
            f"page of YAML (the shipped ones are under 5 KB)"
        )


class _RefusedYaml(yaml.YAMLError):
    """YAML that parses but goes beyond the limits of a scenario file, at ``mark``."""

    def __init__(self, problem: str, mark: Any) -> None:
        super().__init__(problem)
        self.problem = problem
        self.mark = mark


class ScenarioLoader(yaml.SafeLoader):
    """PyYAML's safe loader with the limits above, checked while the file is composed.

    The expanded size of every node is counted as it is composed (an alias costs
    what it stands for), so a bomb stops at the first level that goes past
    :data:`MAX_YAML_NODES`, after a few thousand nodes of work.
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0
        #: Expanded size of each composed node, by id: nodes live as long as the loader.
        self._sizes: dict[int, int] = {}

    def compose_node(self, parent: yaml.Node | None, index: int) -> yaml.Node | None:
        event = self.peek_event()  # type: ignore[no-untyped-call]
        if isinstance(event, yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise _RefusedYaml(
                    f"more than {MAX_ALIASES} aliases (*{event.anchor}): a scenario "
                    f"needs few, and nested ones can expand beyond any size",
                    event.start_mark,
                )
        elif self._depth >= MAX_YAML_DEPTH:
            raise _RefusedYaml(
                f"nested more than {MAX_YAML_DEPTH} levels deep: a scenario needs 4",
                event.start_mark,
            )
        self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if node is None:
            return None
        size = self._sizes.get(id(node))
        if size is None:
            size = 1 + sum(self._sizes.get(id(child), 1) for child in _children(node))
            self._sizes[id(node)] = size
        if size > MAX_YAML_NODES:
            raise _RefusedYaml(
                f"more than {MAX_YAML_NODES} values once its aliases are expanded: a "
                f"scenario has a few hundred",
                node.start_mark,
            )
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        """A mapping whose explicit keys are unique (a merge ``<<`` may still override)."""
        seen: dict[object, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            key = self.construct_object(key_node, deep=deep)
            try:
                first = seen.get(key)
            except TypeError:
                continue  # unhashable: the base constructor reports it
            if first is None:
                seen[key] = key_node.start_mark.line + 1
            else:
                raise _RefusedYaml(
                    f"duplicate key {show_value(key)} (first on line {first}): a key may appear "
                    f"only once in a mapping",
                    key_node.start_mark,
                )
        mapping: dict[Any, Any] = super().construct_mapping(node, deep=deep)
        return mapping

    def construct_bounded_int(self, node: yaml.ScalarNode) -> int:
        """An integer, unless its text is too long for any field."""
        text = str(node.value)
        if len(text) > MAX_INT_CHARS:
            raise _RefusedYaml(
                f"an integer of {len(text)} characters: no field takes more than {MAX_INT_CHARS}",
                node.start_mark,
            )
        return self.construct_yaml_int(node)


ScenarioLoader.add_constructor("tag:yaml.org,2002:int", ScenarioLoader.construct_bounded_int)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def load_yaml(text: str, source: str) -> dict[str, Any]:
    """Parse YAML into the mapping a scenario is, or raise a one-line ConfigError."""
    loader = ScenarioLoader(text)
    try:
        data = loader.get_single_data()
    except _RefusedYaml as exc:
        where = f"{source}:{exc.mark.line + 1}" if exc.mark else source
        raise ConfigError(f"{where}: {exc.problem}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = exc.problem or exc.context or "invalid YAML"
        raise ConfigError(f"{where}: YAML syntax error: {problem}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: YAML error: {exc}") from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}:1: a scenario must be a mapping with swarm, modems, nodes and links "
            f"(got {'an empty file' if data is None else type(data).__name__})"
        )
    return data


def dump_yaml(data: Mapping[str, Any]) -> str:
    """``data`` as YAML that reads like a scenario: keys in the given order, small parts
    on one line."""
    return yaml.dump(data, Dumper=_dumper(), sort_keys=False, allow_unicode=True, width=100)


def _is_scalar(value: object) -> bool:
    return isinstance(value, (str, int, float, bool))


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    """A list of names on one line, as a person writes it: ``[relay, iv1, inspector]``."""
    flow = all(_is_scalar(item) for item in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


def _represent_dict(dumper: yaml.SafeDumper, data: dict[Any, Any]) -> yaml.Node:
    """A small mapping of scalars on one line: ``pose: {north_m: 150.0, ...}``."""
    flow = len(data) <= _FLOW_MAPPING_SIZE and all(_is_scalar(item) for item in data.values())
    return dumper.represent_mapping("tag:yaml.org,2002:map", data, flow_style=flow)


#: Mappings up to this size (a pose, a vehicle, a camera) are written on one line.
_FLOW_MAPPING_SIZE = 4


def _dumper() -> type[yaml.SafeDumper]:
    """The safe dumper, writing small parts in flow style so a dump reads like a scenario.

    A fresh subclass per dump: registering representers on a shared class would be
    module-level state.
    """

    class Dumper(yaml.SafeDumper):
        pass

    Dumper.add_representer(list, _represent_list)
    Dumper.add_representer(dict, _represent_dict)
    return Dumper


#: Longest value shown in an error report.
_SHOW_CHARS = 60


def show_value(value: object) -> str:
    """A value as a short, single-line string, spelt as in JSON (and so YAML): ``false``.

    Only the start of the value is spelt out: a value can hold millions of items (an
    expanded alias), and the report shows 60 characters of it.
    """
    text = _json_prefix(value, _SHOW_CHARS + 1)
    return text if len(text) <= _SHOW_CHARS else text[: _SHOW_CHARS - 3] + "..."


class _Punctuation(str):
    """A piece of JSON between values (``, ``, ``]``), as opposed to a string value."""


def _json_prefix(value: object, limit: int) -> str:
    """At least the first ``limit`` characters of ``value`` in JSON (all of it if shorter).

    Walks containers with a stack of iterators, so neither the size nor the depth of
    the value matters beyond the part shown.
    """
    pieces: list[str] = []
    size = 0
    stack: list[Iterator[object]] = [iter((value,))]
    while stack and size < limit:
        item = next(stack[-1], stack)  # the stack itself marks the end of an iterator
        if item is stack:
            stack.pop()
            continue
        if isinstance(item, _Punctuation):
            piece = str(item)
        elif isinstance(item, dict):
            piece = "{"
            stack.append(_mapping_pieces(item, limit))
        elif isinstance(item, (list, tuple)):
            piece = "["
            stack.append(_sequence_pieces(item))
        else:
            piece = _json_scalar(item, limit)
        pieces.append(piece)
        size += len(piece)
    return "".join(pieces)


def _sequence_pieces(items: Sequence[object]) -> Iterator[object]:
    for index, item in enumerate(items):
        if index:
            yield _Punctuation(", ")
        yield item
    yield _Punctuation("]")


def _mapping_pieces(items: Mapping[object, object], limit: int) -> Iterator[object]:
    for index, (key, item) in enumerate(items.items()):
        name = key if isinstance(key, str) else str(key)
        yield _Punctuation((", " if index else "") + _json_scalar(name, limit) + ": ")
        yield item
    yield _Punctuation("}")


def _json_scalar(value: object, limit: int) -> str:
    """One scalar in JSON, cut to about ``limit`` characters before it is spelt."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 4 * limit:
        return "an integer of more than 60 digits"  # str() of thousands is slow or refused
    if value is None or isinstance(value, (bool, int, float)):
        return json.dumps(value)
    text = value if isinstance(value, str) else str(value)
    return json.dumps(text[:limit], ensure_ascii=False)
