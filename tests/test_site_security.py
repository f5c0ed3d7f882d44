"""A secured site's Zenoh router, for real: ``umci router`` in a subprocess with the
configuration :mod:`umci.site.access` builds (TLS only, mutual TLS, default-deny access
control) from certificates ``umci certs`` made in tmp_path, and client sessions holding
each role's certificate; then a whole ``umci swarm --secure``."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from tests.conftest import free_port
from tests.helpers import ROOT, wait_for
from umci import cli, config, keys
from umci.runtime.swarm import ROUTER_READY
from umci.runtime.zsession import exposure_warnings, zenoh_config
from umci.site import access, certs
from umci.site.roles import Role

TWINBOT = config.load_default()
SWARM = TWINBOT.swarm
UMCI = [sys.executable, "-m", "umci"]
#: The identities the router test's clients hold.
IDENTITIES = [
    (Role.OPERATOR, "operator"),
    (Role.CONSOLE, "console"),
    (Role.OBSERVER, "watcher"),
    (Role.NODE, "relay"),
    (Role.NODE, "iv1"),
    (Role.LINK, "relay"),
    (Role.LINK, "operator"),
]


class Site:
    """A secured router in a subprocess, and client sessions by identity."""

    def __init__(self, directory: Path):
        self.directory = directory
        self.endpoint = f"tls/127.0.0.1:{free_port()}"
        self.sessions: list[Any] = []

    def session(self, role: Role, name: str) -> Any:
        path = certs.paths(self.directory, role, name).certificate.with_suffix(".json5")
        conf = access.client_config(self.directory, role, name, connect=[self.endpoint])
        access.write_config(path, conf)
        opened = zenoh.open(zenoh.Config.from_file(str(path)))
        self.sessions.append(opened)
        return opened


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Site]:
    directory = tmp_path_factory.mktemp("site")
    certs.init_ca(directory)
    for role, name in IDENTITIES:
        certs.issue(directory, role, name)
    secured = Site(directory)
    router_file = access.write_config(
        directory / "router.json5",
        access.router_config(TWINBOT, directory, listen=[secured.endpoint]),
    )
    router = subprocess.Popen(
        [*UMCI, "router", "--zenoh-config", str(router_file)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert router.stdout is not None
        for line in router.stdout:  # ends when the router exits
            if line.startswith(ROUTER_READY):
                break
        assert router.poll() is None, "the secured router did not start"
        yield secured
    finally:
        for opened in secured.sessions:
            opened.close()
        router.send_signal(signal.SIGTERM)
        router.communicate(timeout=10)


class Heard:
    """Samples (or queries) one callback saw, waited for by payload."""

    def __init__(self) -> None:
        self.items: list[bytes] = []
        self._lock = threading.Lock()

    def __call__(self, sample: Any) -> None:
        """Keep ``sample``'s payload (or, for a key expression, its text)."""
        payload = sample if isinstance(sample, zenoh.KeyExpr) else sample.payload
        with self._lock:
            self.items.append(
                str(payload).encode() if isinstance(payload, zenoh.KeyExpr) else payload.to_bytes()
            )

    def has(self, payload: bytes) -> Callable[[], bool]:
        return lambda: payload in self.items


def _no_certificate_config(site: Site, *, endpoint: str | None = None) -> zenoh.Config:
    """A client that trusts the site's CA (so TLS itself would work) but shows no
    certificate; it gives up at once rather than retrying."""
    conf: zenoh.Config = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint or site.endpoint]))
    conf.insert_json5(
        "transport/link/tls/root_ca_certificate", json.dumps(str(site.directory / "ca.pem"))
    )
    return conf


def test_a_client_without_a_certificate_cannot_open_a_session(site: Site, tmp_path: Path) -> None:
    """Opening fails (zenoh raises: no router answered), for TLS without a client
    certificate, for plain TCP on the TLS port, and for a certificate of another CA."""
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(_no_certificate_config(site))
    plain_tcp = _no_certificate_config(site, endpoint=site.endpoint.replace("tls/", "tcp/"))
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(plain_tcp)
    stranger = tmp_path / "other-site"
    certs.init_ca(stranger)
    certs.issue(stranger, Role.OPERATOR, "operator")
    conf = _no_certificate_config(site)
    own = certs.paths(stranger, Role.OPERATOR, "operator")
    conf.insert_json5("transport/link/tls/connect_certificate", json.dumps(str(own.certificate)))
    conf.insert_json5("transport/link/tls/connect_private_key", json.dumps(str(own.key)))
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(conf)


def test_an_observer_hears_statuses_but_its_commands_reach_nothing(site: Site) -> None:
    operator = site.session(Role.OPERATOR, "operator")
    observer = site.session(Role.OBSERVER, "watcher")
    console = site.session(Role.CONSOLE, "console")
    link = site.session(Role.LINK, "operator")  # the operator node's modem plugin
    statuses, queries, frames = Heard(), Heard(), Heard()
    observer.declare_subscriber(f"{keys.swarm_prefix(SWARM)}/rov/*/status", statuses)

    def agent(query: Any) -> None:
        """Stands for the operator agent, which turns a command into frames on its tx."""
        queries(query)
        query.reply(query.key_expr, b"done")

    operator.declare_queryable(keys.rov_cmd_all(SWARM), agent)
    tx = keys.gpli_tx(SWARM, "operator", "ac0")
    link.declare_subscriber(tx, frames)
    status = keys.rov_status(SWARM, 1)
    assert wait_for(lambda: (operator.put(status, b"status"), statuses.has(b"status")())[1])
    assert wait_for(lambda: (operator.put(tx, b"ready"), frames.has(b"ready")())[1])

    goto = keys.rov_cmd(SWARM, 1, keys.Command.GOTO)

    def console_reaches_the_agent() -> bool:
        replies = console.get(goto, payload=b"console", timeout=5)
        return [r.ok.payload.to_bytes() for r in replies if r.ok is not None] == [b"done"]

    assert wait_for(console_reaches_the_agent)
    asked = len(queries.items)
    # Refused by the router's ACL: an empty reply at once, not a timeout (zenoh #1795).
    assert list(observer.get(goto, payload=b"observer", timeout=5)) == []
    observer.put(tx, b"forged")  # around the agent, straight onto the link
    assert list(observer.get(goto, timeout=5)) == []  # the put went through the router first
    assert len(queries.items) == asked
    assert b"observer" not in queries.items
    operator.put(tx, b"legit")
    assert wait_for(frames.has(b"legit"))
    assert b"forged" not in frames.items


def test_a_link_plugin_cannot_publish_another_nodes_rx(site: Site) -> None:
    plugin = site.session(Role.LINK, "relay")
    relay, iv1 = site.session(Role.NODE, "relay"), site.session(Role.NODE, "iv1")
    watcher = site.session(Role.OBSERVER, "watcher")
    to_relay, to_iv1, seen = Heard(), Heard(), Heard()
    relay.declare_subscriber(keys.gpli_rx(SWARM, "relay", "rf1"), to_relay)
    iv1.declare_subscriber(keys.gpli_rx(SWARM, "iv1", "rf1"), to_iv1)
    watcher.declare_subscriber(keys.gpli_all(SWARM), seen)
    own = plugin.declare_publisher(keys.gpli_rx(SWARM, "relay", "rf1"))

    def forge_then_own() -> bool:
        """Whether the watcher heard two own frames (the subscribers may take a moment
        to be declared at the router): until then, one more forged frame, then one own.
        The forged one before the second own went through the router after the watcher's
        subscription was in place, since the first own reached it."""
        if to_relay.items and seen.items.count(b"own") >= 2:
            return True
        plugin.put(keys.gpli_rx(SWARM, "iv1", "rf1"), b"forged goto")
        own.put(b"own")
        return False

    assert wait_for(forge_then_own, every=0.2)
    assert to_iv1.items == []
    assert b"forged goto" not in seen.items


def test_exposure_is_said_for_a_router_beyond_loopback_without_mutual_tls(
    site: Site,
) -> None:
    plain = zenoh_config("router", listen=["tcp/0.0.0.0:7447", "tcp/127.0.0.1:7448"])
    (warning,) = exposure_warnings(plain)
    assert "tcp/0.0.0.0:7447" in warning
    assert "no TLS" in warning
    assert exposure_warnings(zenoh_config("router")) == []  # loopback by default
    secured = access.router_config(TWINBOT, site.directory, listen=["tls/0.0.0.0:7447"])
    assert exposure_warnings(zenoh.Config.from_json5(json.dumps(secured))) == []


def test_umci_certs_refuses_what_would_lose_a_site(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    site = tmp_path / "site"
    assert cli.main(["certs", "issue", str(site), "--role", "node", "relay"]) == 2
    assert "no CA yet" in capsys.readouterr().err
    assert cli.main(["certs", "init", str(site), "--host", "192.0.2.7"]) == 0
    assert cli.main(["certs", "init", str(site)]) == 2
    assert "--force" in capsys.readouterr().err
    assert cli.main(["certs", "issue", str(site), "--role", "node", "relay"]) == 0
    assert cli.main(["certs", "issue", str(site), "--role", "node", "relay"]) == 2
    assert "exists already" in capsys.readouterr().err
    assert cli.main(["certs", "issue", str(site), "--role", "node", "relay", "--force"]) == 0
    keys_written = sorted(p.name for p in site.glob("*-key.pem"))
    assert keys_written == ["ca-key.pem", "node-relay-key.pem", "router-key.pem"]
    for name in keys_written:
        assert stat.S_IMODE((site / name).stat().st_mode) == 0o600, name
    assert certs.issued_identities(site) == [(Role.NODE, "relay")]
    assert cli.main(["certs", "zenoh", str(site), "--listen", "tls/0.0.0.0:7447"]) == 0
    client = json.loads((site / "node-relay.json5").read_text())
    assert client["connect"]["endpoints"] == ["tls/127.0.0.1:7447"]
    zenoh.Config.from_file(str(site / "router.json5"))  # Zenoh reads every key of it


def test_a_certificate_the_acl_does_not_name_connects_and_hears_nothing(site: Site) -> None:
    """Signed by the site's CA after the router read its ACL: mutual TLS lets it in,
    the default deny gives it nothing (``umci certs zenoh`` then a restart would)."""
    certs.issue(site.directory, Role.OBSERVER, "newcomer")
    newcomer = site.session(Role.OBSERVER, "newcomer")
    watcher = site.session(Role.OBSERVER, "watcher")
    operator = site.session(Role.OPERATOR, "operator")
    theirs, ours = Heard(), Heard()
    newcomer.declare_subscriber(keys.everything(SWARM), theirs)
    watcher.declare_subscriber(keys.everything(SWARM), ours)
    status = keys.rov_status(SWARM, 2)
    assert wait_for(lambda: (operator.put(status, b"seen"), ours.has(b"seen")())[1])
    newcomer.put(status, b"from the newcomer")
    # Refused at once; and the router, having answered it, had the put before.
    assert list(newcomer.get(keys.simnet_stats(SWARM), timeout=5)) == []
    operator.put(status, b"after")
    assert wait_for(ours.has(b"after"))
    assert b"from the newcomer" not in ours.items
    # Only its own put, which a session hands its own subscribers without the router.
    assert theirs.items == [b"from the newcomer"]


def test_a_token_on_another_nodes_key_is_not_seen(site: Site) -> None:
    """zenoh #1562 (tokens unfiltered by the ACL) does not show in this Zenoh: the
    tokens an observer and a node declare on keys not theirs reach no one."""
    watcher = site.session(Role.NODE, "relay")
    observer, iv1 = site.session(Role.OBSERVER, "watcher"), site.session(Role.NODE, "iv1")
    live: list[str] = []
    watcher.liveliness().declare_subscriber(
        keys.alive(SWARM), lambda sample: live.append(str(sample.key_expr)), history=True
    )
    tokens = [observer.liveliness().declare_token(keys.alive(SWARM, "ghost"))]
    # Its answer comes after the router has handled the token declared before it.
    assert list(observer.get(keys.rov_cmd(SWARM, 1, keys.Command.ARM), timeout=5)) == []
    tokens += [
        iv1.liveliness().declare_token(keys.alive(SWARM, "scout")),
        iv1.liveliness().declare_token(keys.alive(SWARM, "iv1")),  # its own, declared last
    ]
    try:
        assert wait_for(lambda: live)
        replies = watcher.liveliness().get(keys.alive(SWARM), timeout=5)
        held = {str(reply.ok.key_expr) for reply in replies if reply.ok is not None}
        assert held == {keys.alive(SWARM, "iv1")}
        assert live == [keys.alive(SWARM, "iv1")]
    finally:
        for token in tokens:
            token.undeclare()


TEMPLATE = ROOT / "deploy" / "zenoh" / "router-secure.json5"


def test_the_template_is_what_umci_certs_zenoh_writes_for_twinbot() -> None:
    """deploy/zenoh/router-secure.json5 is the generator's TWINBOT configuration (its
    comments aside): the documented template never drifts from what runs."""
    built = access.router_config(
        TWINBOT,
        Path("site"),
        relative=True,
        listen=["tls/0.0.0.0:7447"],
        identities=access.swarm_identities(TWINBOT),
    )
    lines = TEMPLATE.read_text().splitlines()
    header = [line for line in lines if line.startswith("//")]
    if os.environ.get("UMCI_WRITE_TEMPLATE"):
        text = "\n".join(line.removeprefix("// ").removeprefix("//") for line in header)
        access.write_config(TEMPLATE, built, text)
    body = "\n".join(line for line in lines if not line.startswith("//"))
    assert json.loads(body) == built
    zenoh.Config.from_file(str(TEMPLATE))


@pytest.mark.realtime
def test_the_secured_twinbot_swarm_runs_as_the_plain_one(tmp_path: Path) -> None:
    """Every ROV's status reaches an operator-role client of the swarm's own site."""
    endpoint = f"tls/127.0.0.1:{free_port()}"
    swarm = subprocess.Popen(
        [*UMCI, "swarm", "--secure", "--duration", "150", "--json", "--no-console",
         "--listen", endpoint, "--logs", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    addresses = {node.address for node in TWINBOT.rovs}
    seen: set[int] = set()

    def on_status(sample: Any) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is not None and parsed.addr is not None:
            seen.add(parsed.addr)

    client = tmp_path / "site" / "operator-operator.json5"
    try:
        assert wait_for(client.exists, timeout=30)
        session = zenoh.open(zenoh.Config.from_file(str(client)))
        try:
            session.declare_subscriber(f"{keys.swarm_prefix(SWARM)}/rov/*/status", on_status)
            assert wait_for(lambda: addresses <= seen, timeout=120, every=0.5)
        finally:
            session.close()
        swarm.send_signal(signal.SIGINT)
        out, err = swarm.communicate(timeout=60)
    finally:
        if swarm.poll() is None:
            swarm.kill()
            swarm.communicate()
    assert swarm.returncode == 0, err
    assert "(TLS, mutual TLS, access control)" in err
    report = json.loads(out)
    for name, rov in report["rovs"].items():
        assert rov["first_status_s"] is not None, name  # the swarm's own observer heard it
    assert all(p["state"] == "up" for p in report["plugins"].values())
    assert report["links"]  # the channel service answered the observer's stats query
