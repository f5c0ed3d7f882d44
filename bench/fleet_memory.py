"""Where the memory of a real-time fleet goes, one process kind at a time.

``umci swarm`` runs one process per node, per link plugin and per simulated vehicle,
plus the router and the channel service: 51 for FLEET14 (``deploy/fleet14.yaml``).
Running them all to learn what each costs would take the whole machine, so this
script starts one of each kind against its own router, lets it settle, and prints
its resident memory (RSS, and PSS: RSS with each shared page divided among the
processes that share it, closer to what the machine really spends on shared
libraries) and the heavy packages it imported, then projects the fleet's total as the
count of each kind times its RSS. The operator's image worker (a child process) is
counted with the operator.

    python bench/fleet_memory.py [--settle 20] [--scenario deploy/fleet14.yaml]

What each process imported comes from ``python -X importtime``, which logs every
import, the lazy ones too, to standard error: the script counts modules per
heavy package and names the UMCI modules that pulled it in.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from processes import free_port

from umci import config

ROOT = Path(__file__).resolve().parent.parent
UMCI = [sys.executable, "-X", "importtime", "-m", "umci"]
IMPORT_LINE = re.compile(r"^import time:\s+\d+ \|\s+(\d+) \| (\s*)(\S+)$")
#: Packages worth naming when a process imports them: the heavy ones.
HEAVY = ("cv2", "numba", "llvmlite", "numpy", "scipy", "PIL", "pymavlink", "pydantic")


@dataclass
class Kind:
    """One process kind: how to start it and what it was measured at."""

    name: str
    argv: list[str]
    count: int
    rss_mb: float = 0.0
    pss_mb: float = 0.0
    modules: int = 0
    packages: list[tuple[str, int, str]] = field(default_factory=list)


def tree(pid: int) -> list[int]:
    """``pid`` and every process below it."""
    found = [pid]
    try:
        # Each thread has its own list: the operator starts its image worker from one.
        for task in Path(f"/proc/{pid}/task").iterdir():
            for child in (task / "children").read_text().split():
                found += tree(int(child))
    except OSError:
        pass
    return found


def memory_mb(pid: int) -> tuple[float, float]:
    """RSS and PSS of ``pid``'s process tree, in MB."""
    rss = pss = 0
    for p in tree(pid):
        try:
            rollup = Path(f"/proc/{p}/smaps_rollup").read_text()
        except OSError:
            continue
        for line in rollup.splitlines():
            name, _, rest = line.partition(":")
            if name == "Rss":
                rss += int(rest.split()[0])
            elif name == "Pss":
                pss += int(rest.split()[0])
    return rss / 1024, pss / 1024


def imports(log: Path) -> tuple[int, list[tuple[str, int, str]]]:
    """Modules imported, and per heavy package: its modules and who imported it first.

    ``-X importtime`` prints a module after everything it imported, one level of
    indent deeper per level of nesting, so a module's importer is the next line
    with less indent.
    """
    lines: list[tuple[int, str]] = []
    for line in log.read_text(errors="replace").splitlines():
        match = IMPORT_LINE.match(line)
        if match is not None:
            _cumulative, indent, module = match.groups()
            lines.append((len(indent) // 2, module))
    count: Counter[str] = Counter(module.split(".")[0] for _, module in lines)
    heavy: list[tuple[str, int, str]] = []
    for i, (_, module) in enumerate(lines):
        top = module.split(".")[0]
        if top not in HEAVY or any(top == name for name, _, _ in heavy):
            continue
        ancestors: list[str] = []
        at: int | None = i
        while at is not None:
            level = lines[at][0]
            at = next((j for j in range(at + 1, len(lines)) if lines[j][0] < level), None)
            if at is not None:
                ancestors.append(lines[at][1])
        chain = [name for name in ancestors if name.startswith("umci")]
        if not chain and ancestors:  # imported inside a function of another package
            chain = [f"{ancestors[-1]} (imported in a function)"]
        if len(chain) > 4:  # the importer and the command module are what to change
            chain = [*chain[:2], "...", *chain[-2:]]
        heavy.append((top, count[top], " <- ".join(chain) or "(top level)"))
    return len(lines), heavy


def fleet_scenario(source: Path, workdir: Path) -> tuple[config.Scenario, Path]:
    """The scenario with every vehicle on a free UDP port (another run may hold 1455x)."""
    text = source.read_text()
    for port in sorted(set(re.findall(r"udpin:127\.0\.0\.1:(\d+)", text))):
        text = text.replace(f'udpin:127.0.0.1:{port}"', f'udpin:127.0.0.1:{free_port()}"')
    path = workdir / source.name
    path.write_text(text)
    return config.load_scenario(path), path


def kinds(scenario: config.Scenario, path: Path, endpoint: str) -> list[Kind]:
    """One of each process kind ``umci swarm`` starts for ``scenario``."""
    common = ["--config", str(path), "--connect", endpoint]
    link = next(li for li in scenario.links if li.master != scenario.operator.name)
    rov = next(r for r in scenario.rovs if r.vehicle is not None and r.vehicle.simulated)
    plugins = sum(len(li.nodes) for li in scenario.links)
    vehicles = sum(1 for r in scenario.rovs if r.vehicle is not None and r.vehicle.simulated)
    state = ["--state-dir", str(path.parent / "state")]
    return [
        Kind("simnet", [*UMCI, "simnet", *common], 1),
        Kind(
            "link sim",
            [*UMCI, "link", "sim", *common, "--node", link.master, "--link", link.name],
            plugins,
        ),
        Kind("vehicle-sim", [*UMCI, "vehicle-sim", *common, "--name", rov.name], vehicles),
        Kind(
            "node (operator)",
            [*UMCI, "node", *common, "--name", scenario.operator.name, *state],
            1,
        ),
        Kind(
            "node (ROV)", [*UMCI, "node", *common, "--name", rov.name, *state], len(scenario.rovs)
        ),
    ]


def measure(kind: Kind, workdir: Path, settle_s: float) -> None:
    """Start ``kind``, sample its memory while it settles, keep the last figures."""
    log = workdir / f"{kind.name.replace(' ', '_')}.log"
    with log.open("w") as err:
        proc = subprocess.Popen(kind.argv, stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT)
    try:
        deadline = time.monotonic() + settle_s
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.5)
            kind.rss_mb, kind.pss_mb = memory_mb(proc.pid)
        if proc.poll() is not None:
            sys.exit(f"{kind.name} exited with status {proc.returncode}; see {log}")
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    kind.modules, kind.packages = imports(log)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "deploy" / "fleet14.yaml")
    parser.add_argument("--settle", type=float, default=20.0, help="seconds per process")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="umci-fleet-memory-") as tmp:
        workdir = Path(tmp)
        scenario, path = fleet_scenario(args.scenario, workdir)
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        router = Kind("router", [*UMCI, "router", "--listen", endpoint], 1)
        log = workdir / "router.log"
        with log.open("w") as err:
            proc = subprocess.Popen(router.argv, stdout=subprocess.PIPE, stderr=err, text=True)
        try:
            assert proc.stdout is not None
            proc.stdout.readline()  # the router's ready line
            time.sleep(1.0)
            router.rss_mb, router.pss_mb = memory_mb(proc.pid)
            measured = [router]
            # The channel service keeps running while the others are measured: the
            # link plugin and the nodes behave as in a swarm only when it answers.
            simnet, *others = kinds(scenario, path, endpoint)
            with (workdir / "simnet.log").open("w") as err:
                channel = subprocess.Popen(
                    simnet.argv, stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT
                )
            try:
                time.sleep(args.settle)
                simnet.rss_mb, simnet.pss_mb = memory_mb(channel.pid)
                measured.append(simnet)
                for kind in others:
                    measure(kind, workdir, args.settle)
                    measured.append(kind)
            finally:
                channel.terminate()
                channel.wait(10)
            simnet.modules, simnet.packages = imports(workdir / "simnet.log")
            router.modules, router.packages = imports(log)
        finally:
            proc.terminate()
            proc.wait(10)
    print(f"{scenario.swarm}: one process of each kind, {args.settle:g} s each\n")
    print(f"{'process':<16} {'count':>5} {'RSS MB':>7} {'PSS MB':>7} {'modules':>7}  heavy imports")
    total_rss = total_pss = 0.0
    processes = 0
    for kind in measured:
        heavy = [f"{top} ({n})" for top, n, _ in kind.packages]
        print(
            f"{kind.name:<16} {kind.count:>5} {kind.rss_mb:>7.1f} {kind.pss_mb:>7.1f} "
            f"{kind.modules:>7}  {', '.join(heavy) or '-'}"
        )
        total_rss += kind.count * kind.rss_mb
        total_pss += kind.count * kind.pss_mb
        processes += kind.count
    print(
        f"\nprojected for the fleet: {processes} processes, "
        f"{total_rss:.0f} MB RSS summed (what `umci swarm` reports as children_rss_mb); "
        f"{total_pss:.0f} MB PSS, an upper bound: with more processes sharing the "
        "libraries, each one's share is smaller"
    )
    print("\nwho imports the heavy packages (first importer <- its importer ...):")
    for kind in measured:
        for top, _, chain in kind.packages:
            print(f"  {kind.name:<16} {top:<10} <- {chain}")


if __name__ == "__main__":
    main()
