"""``umci swarm``: a whole scenario as real processes on one computer, supervised.

It starts a Zenoh router, the channel service, one ``umci link sim`` per node and
link (or, with ``emulated``, the real serial plugin on an emulated modem: ``s100``
for RF links, ``s2cr`` for acoustic ones), one ``umci vehicle-sim`` per ROV whose
vehicle is simulated (it answers the MAVLink of the ROV's ``vehicle.mavlink`` and
publishes the true pose the channel service reads), and one ``umci node`` per
node; restarts any child that dies (with a growing delay, so a child that cannot
start does not spin); and watches the client keys from its own session: every
ROV's statuses and images, every link plugin's state. A live table shows them; at
the end (``--duration``, Ctrl-C or SIGTERM) every child is stopped, none is left
behind, and the report is printed in the schema of ``umci sim`` (the fields real
time can fill, the links' figures from the channel service).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from umci import keys
from umci.config import Medium, Scenario
from umci.runtime import messages
from umci.runtime.zsession import open_session

#: A child that dies in its first minute is started again after 0.2 s, then 0.4,
#: 0.8 ... up to 30 s; one that had run longer (a crash, not a crash loop) at once.
FIRST_BACKOFF_S = 0.2
MAX_BACKOFF_S = 30.0
#: A child that ran this long before dying starts its backoff afresh.
HEALTHY_S = 60.0
#: How long a child may take to stop after SIGTERM before it is killed.
STOP_TIMEOUT_S = 10.0
#: How long the report waits for the channel service's figures.
STATS_TIMEOUT_S = 5.0


@dataclass
class Child:
    """One supervised process."""

    name: str
    args: list[str]
    log: Path
    proc: subprocess.Popen[bytes] | None = None
    started: float = 0.0
    restarts: int = 0
    backoff_s: float = FIRST_BACKOFF_S
    due: float = 0.0


@dataclass
class RovSeen:
    """What the swarm's own session saw of one ROV."""

    statuses: list[float] = field(default_factory=list)
    last: dict[str, Any] = field(default_factory=dict)
    images: int = 0
    image_bytes: int = 0


class Swarm:
    """The processes of one scenario and what their keys say."""

    def __init__(
        self,
        scenario: Scenario,
        config_path: Path,
        endpoint: str,
        log_dir: Path,
        *,
        emulated: bool = False,
    ):
        self.scenario = scenario
        self.endpoint = endpoint
        self.log_dir = log_dir
        umci = [sys.executable, "-m", "umci"]
        common = ["--config", str(config_path), "--connect", endpoint]
        self.children = [
            Child("router", [*umci, "router", "--listen", endpoint], log_dir / "router.log")
        ]
        self.children.append(Child("simnet", [*umci, "simnet", *common], log_dir / "simnet.log"))
        for link in scenario.links:
            device = _device(scenario, link.name) if emulated else "sim"
            for node in link.nodes:
                where = ["--node", node, "--link", link.name]
                if device != "sim":
                    pty = log_dir / f"pty-{link.name}-{node}"
                    self.children.append(
                        Child(
                            f"modem {link.name}/{node}",
                            [*umci, "modem-emu", device, *common, *where, "--pty", str(pty)],
                            log_dir / f"modem-{link.name}-{node}.log",
                        )
                    )
                    where += ["--port", str(pty)]
                self.children.append(
                    Child(
                        f"link {link.name}/{node}",
                        [*umci, "link", device, *common, *where],
                        log_dir / f"link-{link.name}-{node}.log",
                    )
                )
        for rov in scenario.rovs:
            if rov.vehicle is not None and rov.vehicle.simulated:
                self.children.append(
                    Child(
                        f"vehicle {rov.name}",
                        [*umci, "vehicle-sim", *common, "--name", rov.name],
                        log_dir / f"vehicle-{rov.name}.log",
                    )
                )
        # A restarted ROV node resumes its order sequence from the state directory.
        state = ["--state-dir", str(log_dir / "state")]
        for node in scenario.nodes:
            self.children.append(
                Child(
                    f"node {node.name}",
                    [*umci, "node", *common, "--name", node.name, *state],
                    log_dir / f"node-{node.name}.log",
                )
            )
        self.rovs = {rov.address: RovSeen() for rov in scenario.rovs}
        self.plugins: dict[str, dict[str, Any]] = {}
        self.channel: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._session: zenoh.Session | None = None
        self.started = time.monotonic()
        self.cpu_s = 0.0

    # --- processes ---------------------------------------------------------------------

    def start(self) -> None:
        """Start every child, the router first (the others wait for it anyway)."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for child in self.children:
            self._spawn(child)
        swarm = self.scenario.swarm
        self._session = open_session(connect=[self.endpoint])
        self._subscribers = [
            self._session.declare_subscriber(
                f"{keys.swarm_prefix(swarm)}/rov/*/status", self._on_status
            ),
            self._session.declare_subscriber(
                f"{keys.swarm_prefix(swarm)}/rov/*/image", self._on_image
            ),
            self._session.declare_subscriber(keys.gpli_all(swarm), self._on_gpli),
        ]

    def _spawn(self, child: Child) -> None:
        out = child.log.open("ab")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        child.proc = subprocess.Popen(child.args, stdout=out, stderr=subprocess.STDOUT, env=env)
        out.close()
        child.started = time.monotonic()

    def supervise(self) -> list[str]:
        """Restart the children that died; what happened, for the log."""
        now = time.monotonic()
        notes = []
        for child in self.children:
            proc = child.proc
            if proc is not None and proc.poll() is not None:
                if now - child.started > HEALTHY_S:
                    child.backoff_s = 0.0
                child.due = now + child.backoff_s
                notes.append(
                    f"{child.name} exited ({proc.returncode}); restarting in {child.backoff_s:g} s"
                )
                child.backoff_s = min(max(FIRST_BACKOFF_S, child.backoff_s * 2), MAX_BACKOFF_S)
                child.proc = None
            if child.proc is None and now >= child.due:
                child.restarts += 1
                self._spawn(child)
                notes.append(f"{child.name} restarted")
        return notes

    def stop(self) -> None:
        """Stop every child: SIGTERM, then SIGKILL for those still running."""
        self.cpu_s = sum(cpu_seconds(c.proc.pid) for c in self.children if c.proc is not None)
        if self._session is not None:
            self.channel = self._channel_report(self._session)
            self._session.close()
            self._session = None
        running = [
            c.proc for c in reversed(self.children) if c.proc is not None and c.proc.poll() is None
        ]
        for proc in running:
            proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for proc in running:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    # --- what the keys say -------------------------------------------------------------

    def _on_status(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is None or parsed.addr not in self.rovs:
            return
        status = messages.unpack(sample.payload.to_bytes())
        with self._lock:
            seen = self.rovs[parsed.addr]
            seen.statuses.append(time.monotonic())
            seen.last = status

    def _on_image(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is None or parsed.addr not in self.rovs:
            return
        image = messages.unpack(sample.payload.to_bytes())
        if image.get("complete"):
            with self._lock:
                seen = self.rovs[parsed.addr]
                seen.images += 1
                seen.image_bytes += len(image.get("debt") or b"")

    def _on_gpli(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is None or parsed.stream is not keys.GpliStream.STATE:
            return
        with self._lock:
            self.plugins[f"{parsed.link}/{parsed.node}"] = messages.unpack(
                sample.payload.to_bytes()
            )

    def _channel_report(self, session: zenoh.Session) -> dict[str, Any]:
        """The channel service's traffic figures (empty when it does not answer)."""
        for reply in session.get(keys.simnet_stats(self.scenario.swarm), timeout=STATS_TIMEOUT_S):
            if reply.ok is not None:
                report: dict[str, Any] = messages.unpack(reply.ok.payload.to_bytes())
                return report
        return {}

    # --- reporting ---------------------------------------------------------------------

    def rows(self) -> list[dict[str, Any]]:
        """One row per ROV for the live table."""
        now = time.monotonic()
        rows = []
        with self._lock:
            for rov in self.scenario.rovs:
                seen = self.rovs[rov.address]
                age = now - seen.statuses[-1] if seen.statuses else None
                rows.append(
                    {
                        "rov": rov.name,
                        "hops": self.scenario.hops(rov.name),
                        "statuses": len(seen.statuses),
                        "last_status_s": None if age is None else round(age, 1),
                        "position": None
                        if not seen.last
                        else (seen.last.get("x_m"), seen.last.get("y_m"), seen.last.get("z_m")),
                        "images": seen.images,
                    }
                )
        return rows

    def report(self) -> dict[str, Any]:
        """The run in the schema of ``umci sim``, for what real time can fill."""
        duration = time.monotonic() - self.started
        # Rates over the time traffic flowed (the children take a few seconds to start).
        traffic = self.channel.get("duration_s") or duration
        with self._lock:
            rovs = {}
            for rov in self.scenario.rovs:
                seen = self.rovs[rov.address]
                gaps = [b - a for a, b in zip(seen.statuses, seen.statuses[1:], strict=False)]
                rovs[rov.name] = {
                    "hops": self.scenario.hops(rov.name),
                    "status_interval_s_mean": round(sum(gaps) / len(gaps), 3) if gaps else 0.0,
                    "status_interval_s_max": round(max(gaps, default=0.0), 3),
                    "image_goodput_bps": round(seen.image_bytes * 8 / traffic, 2),
                    "images_delivered": seen.images,
                }
            plugins = dict(self.plugins)
        return {
            "scenario": self.scenario.swarm,
            "profile": "default",
            "sim_seconds": round(duration, 3),
            "wall_seconds": round(duration, 3),
            # The channel service's figures, over the time since the first transmission.
            "links": self.channel.get("links", {}),
            "traffic_seconds": round(traffic, 3),
            "rovs": rovs,
            "plugins": plugins,
            "restarts": {c.name: c.restarts for c in self.children if c.restarts},
            # CPU the children used, as a share of this computer's cores over the run.
            "cpu_fraction": round(self.cpu_s / (duration * (os.cpu_count() or 1)), 3),
        }


def _device(scenario: Scenario, link: str) -> str:
    """The plugin that drives a link's emulated modems: RF is an S100, acoustic an S2CR;
    optical links (no serial modem of their own here) stay simulated."""
    medium = scenario.modem_of(link).medium
    return {Medium.RF: "s100", Medium.ACOUSTIC: "s2cr"}.get(medium, "sim")


def cpu_seconds(pid: int) -> float:
    """User and system CPU seconds of a running process (Linux /proc; 0 elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
