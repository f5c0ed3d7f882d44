"""Reading, validating and writing scenario files, and the scenarios shipped in the package.

Loading is three-stage. Pydantic checks the shape of every field and reports all
field errors at once; then the scenario's semantic checks (unique names and
addresses, a topology that is a tree rooted at the operator, ...) run and stop at
the first problem, since later ones often follow from it; then the key a
``security:`` block names is read from its file (:mod:`umci.config.security`),
relative to the scenario file. Any problem raises one
:class:`~umci.errors.ConfigError`, located in the file (:mod:`umci.config.errors`).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from umci.config.errors import report
from umci.config.schema import Scenario
from umci.config.security import Security, load_key
from umci.config.yaml_io import MAX_SCENARIO_BYTES, check_size, dump_yaml, load_yaml
from umci.errors import ConfigError

#: Scenarios shipped in the package (``umci/scenarios/<name>.yaml``).
PACKAGED_SCENARIOS = ("twinbot", "merbots")
#: The scenario ``umci swarm`` runs with no file.
DEFAULT_SCENARIO = "twinbot"


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario file; any problem raises :class:`ConfigError`.

    Reads at most :data:`MAX_SCENARIO_BYTES` and one more byte, so a huge file (or
    ``/dev/zero``) is refused without being read.
    """
    file = Path(path)
    try:
        with file.open("rb") as stream:
            raw = stream.read(MAX_SCENARIO_BYTES + 1)
        check_size(len(raw), str(file))
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{file}: no such scenario file") from None
    except IsADirectoryError:
        raise ConfigError(f"{file}: is a directory, not a scenario file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{file}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read: {exc.strerror}") from None
    return parse_scenario(text, str(file), base=file.parent)


def packaged_text(name: str = DEFAULT_SCENARIO) -> str:
    """A scenario file shipped in the package, as shipped (comments included)."""
    if name not in PACKAGED_SCENARIOS:
        raise ConfigError(
            f"no packaged scenario {name!r}; there are {', '.join(PACKAGED_SCENARIOS)}"
        )
    # importlib.resources, not a path next to __file__: works from a wheel or a zip.
    return (resources.files("umci") / "scenarios" / f"{name}.yaml").read_text(encoding="utf-8")


def load_packaged(name: str = DEFAULT_SCENARIO) -> Scenario:
    """A scenario shipped in the package, validated."""
    return parse_scenario(packaged_text(name), f"umci/scenarios/{name}.yaml")


def load_default() -> Scenario:
    """The embedded default scenario (TWINBOT), so that ``umci swarm`` needs no file."""
    return load_packaged(DEFAULT_SCENARIO)


def parse_scenario(text: str, source: str = "<string>", *, base: Path | None = None) -> Scenario:
    """Validate scenario YAML ``text``; ``source`` names it in error messages, ``base``
    is the directory a relative ``security.key_file`` is in (default: the current one)."""
    check_size(len(text.encode("utf-8", errors="surrogatepass")), source)
    data = load_yaml(text, source)
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(report(exc, data, text, source)) from None
    if scenario.security is not None:
        try:
            load_key(scenario.security, Path.cwd() if base is None else base)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    return scenario


def with_security(scenario: Scenario, key_file: Path) -> Scenario:
    """``scenario`` authenticated with the key in ``key_file`` and the default tag and
    counter lengths (``umci sim --secure`` on a scenario with no ``security:``)."""
    security = load_key(Security(key_file=str(key_file.resolve())), Path.cwd())
    return scenario.model_copy(update={"security": security})


def with_fresh_key(scenario: Scenario, directory: Path) -> Scenario:
    """``scenario`` authenticated under a fresh random key, written to
    ``directory/frames.key`` (readable by its owner only, never printed): what ``umci
    sim --secure`` and ``umci swarm --secure`` run when the scenario has no
    ``security:`` of its own."""
    from umci.config.security import new_key, write_key_file

    key_file = directory / "frames.key"
    write_key_file(key_file, new_key())
    return with_security(scenario, key_file)


def dump_scenario(scenario: Scenario) -> str:
    """The resolved scenario as YAML: every default filled in, loadable to an equal one.

    Keys come in the models' field order, so the output is stable; absent optional
    parts (a description, the operator's vehicle) are left out rather than null.
    """
    data = scenario.model_dump(mode="json", exclude_none=True)
    return dump_yaml(data)
