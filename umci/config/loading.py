"""Reading, validating and writing scenario files, and the scenarios shipped in the package.

Loading is two-stage. Pydantic checks the shape of every field and reports all
field errors at once; then the scenario's semantic checks (unique names and
addresses, a topology that is a tree rooted at the operator, ...) run and stop at
the first problem, since later ones often follow from it. Any problem raises one
:class:`~umci.errors.ConfigError`, located in the file (:mod:`umci.config.errors`).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from umci.config.errors import report
from umci.config.schema import Scenario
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
    return parse_scenario(text, str(file))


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


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Validate scenario YAML ``text``; ``source`` names it in error messages."""
    check_size(len(text.encode("utf-8", errors="surrogatepass")), source)
    data = load_yaml(text, source)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(report(exc, data, text, source)) from None


def dump_scenario(scenario: Scenario) -> str:
    """The resolved scenario as YAML: every default filled in, loadable to an equal one.

    Keys come in the models' field order, so the output is stable; absent optional
    parts (a description, the operator's vehicle) are left out rather than null.
    """
    data = scenario.model_dump(mode="json", exclude_none=True)
    return dump_yaml(data)
