"""``umci sim --record`` and ``umci report``: a simulated run's record, and the report
drawn from it equal to what the simulator reported of the same run.

Each scenario is run once by the real commands (``umci sim --json --record``, then
``umci report``) and the report's numbers are compared with the simulator's own; the
record is read back as ``umci replay`` and Foxglove would read it.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from tests.helpers import run_umci
from umci import config, keys
from umci.camera.pipeline import ImagePipeline
from umci.codecs import debt, quality
from umci.record.mcap_file import DERIVED, RecordWriter, Sample, read
from umci.report import paper, psnr
from umci.report.folder import NO_GROUND_TRUTH, write_report
from umci.report.load import load
from umci.report.numbers import rov_names
from umci.runtime import messages
from umci.runtime.operator_feed import OperatorFeed
from umci.simnet.world import SimOptions, simulate
from umci.stack.operator_session import StatusReceived
from umci.stack.status import RovStatus

#: The per-ROV figures the multi-hop simulator reports that a record holds too.
ROV_FIGURES = (
    "hops", "status_interval_s_mean", "status_interval_s_max", "first_status_s",
    "status_interval_bound_s", "status_interval_typical_s", "image_goodput_bps",
    "images_delivered",
)  # fmt: skip
#: MERBOTS long enough for the mission's drive out of range (at 200 s) and its recovery.
RUNS = {"merbots": ("deploy/merbots.yaml", "240"), "twinbot": ("deploy/twinbot.yaml", "120")}


@dataclass(frozen=True)
class Run:
    """One scenario's ``umci sim --json`` report, its record and the report folder."""

    sim: dict[str, Any]
    record: Path
    folder: Path
    report: dict[str, Any]


def without_wall_time(report: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in report.items() if k != "wall_seconds"}


@pytest.fixture(scope="module", params=sorted(RUNS))
def run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Run:
    scenario, duration = RUNS[request.param]
    where = tmp_path_factory.mktemp(request.param)
    record = where / "run.mcap"
    sim = run_umci("sim", scenario, "--duration", duration, "--seed", "1", "--json",
                   "--record", str(record))  # fmt: skip
    assert sim.returncode == 0, sim.stderr
    folder = where / "report"
    report = run_umci("report", str(record), "-o", str(folder))
    assert report.returncode == 0, report.stderr
    assert "umci report:" in report.stdout
    return Run(json.loads(sim.stdout), record, folder,
               json.loads((folder / "report.json").read_text()))  # fmt: skip


def test_recording_does_not_change_the_run(run: Run) -> None:
    scenario, duration = RUNS[run.sim["scenario"]]
    plain = run_umci("sim", scenario, "--duration", duration, "--seed", "1", "--json")
    assert plain.returncode == 0, plain.stderr
    assert without_wall_time(json.loads(plain.stdout)) == without_wall_time(run.sim)


def test_the_reports_links_are_the_simulators(run: Run) -> None:
    assert run.report["links"] == run.sim["links"]
    assert list(run.report["links"]) == list(run.sim["links"])  # and in the same order


def test_images_and_orders_are_the_simulators(run: Run) -> None:
    assert run.report["orders"] == run.sim["orders"]
    assert any(o["accepted"] for o in run.sim["orders"].values())  # there were orders
    for name, images in run.sim["images"].items():
        assert images["delivered"] > 0
        for figure in ("delivered", "goodput_bps"):
            assert run.report["images"][name][figure] == images[figure]


def test_status_figures_are_the_simulators(run: Run) -> None:
    for name, figures in run.sim.get("rovs", {}).items():  # the multi-hop world's
        assert {k: run.report["rovs"][name][k] for k in ROV_FIGURES} == {
            k: figures[k] for k in ROV_FIGURES
        }
    for figures in run.report["rovs"].values():
        assert figures["statuses"] > 1
        assert figures["status_interval_bound_s"] > 0


@pytest.mark.parametrize("run", ["merbots"], indirect=True)  # its mission drives out of range
def test_the_operator_saw_the_link_lost_and_recovered(run: Run) -> None:
    (rov,) = run.report["rovs"].values()
    assert rov["link_losses"] >= 1
    assert rov["link_restored"] == rov["link_losses"]
    assert rov["recovered"] >= 1


def test_every_figure_of_the_page_is_a_png_and_nothing_is_fetched(run: Run) -> None:
    html = (run.folder / "index.html").read_text()
    shown = re.findall(r"<img src='([^']+)'", html)
    assert shown == run.report["figures"]
    assert len(shown) >= 8
    for name in shown:
        assert (run.folder / name).read_bytes().startswith(b"\x89PNG\r\n\x1a\n"), name
    assert not re.search(r"(src|href)=['\"]?(https?:)?//", html)
    assert "psnr.png" in shown  # a simulated record holds the ground truth
    assert NO_GROUND_TRUTH not in run.report["notes"]


def test_the_sim_record_holds_one_ground_truth_per_offered_image(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every image the pipeline offers is in the record, in order, with the frame it
    was coded from: its DEBT decodes close to that frame."""
    offered: list[bytes] = []
    offer = ImagePipeline.offer

    def counted(self: ImagePipeline, *args: Any) -> bytes | None:
        image = offer(self, *args)
        if image is not None:
            offered.append(image)
        return image

    monkeypatch.setattr(ImagePipeline, "offer", counted)
    scenario = config.load_packaged("merbots")
    path = tmp_path / "merbots.mcap"
    simulate(scenario, SimOptions(duration_s=60, record=path))
    (rov,) = scenario.rovs
    truths = [messages.unpack(m.data) for m in read(path)
              if m.topic == keys.camera_offered(scenario.swarm, rov.name)]  # fmt: skip
    assert len(offered) >= 3
    assert [t["debt"] for t in truths] == offered
    assert [t["sequence"] for t in truths] == list(range(len(offered)))
    assert {t["addr"] for t in truths} == {rov.address}
    for truth in truths:
        frame = cv2.imdecode(np.frombuffer(truth["png"], np.uint8), cv2.IMREAD_UNCHANGED)
        assert frame.shape[:2] == (240, 320)
        assert quality.psnr(frame, debt.decode(truth["debt"])) > 25


def test_psnr_against_the_bytes_received(run: Run) -> None:
    """Each ROV's PSNR figures: a whole image's is the PSNR of the whole stream against
    its frame, computed here apart, and images get better as their bytes come."""
    record = load(run.record)
    for addr, name in rov_names(record, config.load_packaged(run.sim["scenario"])).items():
        measured = run.report["images"][name]["psnr_db"]
        assert measured["images_measured"] == min(
            measured["images_with_ground_truth"], psnr.MAX_IMAGES
        )
        assert measured["images_measured"] >= 1
        assert measured["whole"] >= 1
        assert 15 < measured["first_prefix_mean"] < measured["last_prefix_mean"] < 60
        whole = set()
        for truth in record.offered[addr]:
            data = truth.value["debt"]
            frame = cv2.imdecode(np.frombuffer(truth.value["png"], np.uint8),
                                 cv2.IMREAD_UNCHANGED)  # fmt: skip
            whole.add((len(data), round(quality.psnr(frame, debt.decode(data)), 2)))
        assert sum(tuple(p) in whole for p in measured["last_prefix"]) >= measured["whole"]


def test_table4_sets_merbots_beside_the_paper(run: Run) -> None:
    table = run.report["table4"]
    assert table["merbots"] is (run.sim["scenario"] == "merbots")
    assert [row["direction"] for row in table["rows"]] == list(run.sim["links"])
    for row in table["rows"]:
        for figure, cell in row["figures"].items():
            assert cell["value"] == run.sim["links"][row["direction"]][figure]
            if table["merbots"]:
                side = "rov" if row["direction"].startswith("bluerov") else "op"
                assert cell["paper"]["0.0"] == paper.TABLE4.get((0.0, side, figure))


def test_the_record_reads_back_with_its_foxglove_channels(run: Run) -> None:
    swarm = run.sim["scenario"]
    topics: dict[str, int] = {}
    last = 0
    for message in read(run.record):
        topics[message.topic] = topics.get(message.topic, 0) + 1
        assert message.log_time_ns >= last  # virtual time only goes forward
        last = message.log_time_ns
    assert last <= run.sim["sim_seconds"] * 1e9
    scenario = config.load_packaged(swarm)
    addr = scenario.rovs[0].address
    for key in (keys.rov_status(swarm, addr), keys.rov_image(swarm, addr),
                keys.rov_orders(swarm, addr), keys.simnet_events(swarm),
                keys.nav_pose(swarm, scenario.rovs[0].name)):  # fmt: skip
        assert topics.get(key), key
    with run.record.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    derived = {c.topic for c in summary.channels.values() if c.metadata.get("kind") == DERIVED}
    assert {f"foxglove/rov/{addr}/image", f"foxglove/rov/{addr}/status", "foxglove/tf",
            f"foxglove/{scenario.rovs[0].name}/pose"} <= derived  # fmt: skip
    schemas = {s.name for s in summary.schemas.values()}
    assert {"foxglove.CompressedImage", "foxglove.PoseInFrame", "foxglove.FrameTransform"} <= (
        schemas
    )


def test_a_file_that_is_not_a_record_is_refused(tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("not a record\n")
    result = run_umci("report", str(text), "-o", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "is not an MCAP file" in result.stderr
    empty = tmp_path / "empty.mcap"
    with empty.open("wb") as stream:
        writer = Writer(stream)
        writer.start()
        writer.finish()
    result = run_umci("report", str(empty), "-o", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "holds no UMCI key" in result.stderr
    assert not (tmp_path / "out").exists()


def test_a_real_time_record_reports_from_the_packaged_scenario(tmp_path: Path) -> None:
    """A record without a scenario of its own (umci swarm --record's), with channel
    events as the real-time channel service publishes them: no sizes nor delays."""
    path = tmp_path / "real.mcap"
    writer = RecordWriter(path, metadata={"swarm": "merbots"})
    start = 1_700_000_000_000_000_000

    def put(key: str, value: dict[str, Any], at_s: float) -> None:
        writer.write(Sample(key, messages.pack(value), messages.MSGPACK, "put", None,
                            start + round(at_s * 1e9)))  # fmt: skip

    status = {"x_m": 1.0, "y_m": 2.0, "z_m": 1.5, "heading_deg": 0, "recovered": False,
              "interval_bound_s": 2.0, "interval_typical_s": 0.6}  # fmt: skip
    for k in range(10):
        put(
            keys.simnet_events("merbots"),
            {
                "t": 100.0 + k,
                "event": "tx",
                "link": "rf0",
                "from": "bluerov",
                "frames": 1,
                "bytes": 60,
            },
            k,
        )
        put(
            keys.simnet_events("merbots"),
            {"t": 100.3 + k, "event": "rx", "link": "rf0", "from": "bluerov", "to": "operator"},
            k + 0.3,
        )
        put(keys.rov_status("merbots", 1), {**status, "t": 5000.0 + k}, k + 0.3)
    writer.close()
    report = write_report(path, tmp_path / "out")
    uplink = report["links"]["bluerov->operator"]
    assert (uplink["frames_sent"], uplink["frames_received"]) == (10, 10)
    assert uplink["iat_ms_mean"] == pytest.approx(1000.0)
    assert uplink["throughput_bps"] == 0  # the events do not say the bytes received
    assert any("do not say each reception's size" in note for note in report["notes"])
    assert NO_GROUND_TRUTH in report["notes"]
    assert report["images"]["bluerov"]["psnr_db"] is None
    assert "psnr.png" not in report["figures"]
    # Times are the recorder's (from its first message), not the agent's clock.
    assert report["rovs"]["bluerov"]["first_status_s"] == pytest.approx(0.3)
    assert report["rovs"]["bluerov"]["status_interval_s_mean"] == pytest.approx(1.0)


def _status(t: float, recovered: bool = False) -> StatusReceived:
    return StatusReceived(RovStatus(), recovered, t)


def test_the_feed_says_link_lost_past_the_bound_and_restored_with_the_next_status() -> None:
    feed = OperatorFeed("s", {"rov": 3}, {"rov": 0.5}, {"rov": 2.0})
    feed.start(0.0)
    assert feed.overdue(2.0) == []  # the bound itself is not past it
    (lost,) = feed.overdue(2.5)
    assert lost.key == keys.rov_events("s", 3)
    assert (lost.payload["event"], lost.payload["silent_s"]) == ("link_lost", 2.5)
    assert feed.overdue(3.5) == []  # said once
    status, restored, recovered = feed.received("rov", [_status(4.0, recovered=True)], 4.0)
    assert status.key == keys.rov_status("s", 3)
    assert status.payload["interval_bound_s"] == 2.0
    assert (restored.payload["event"], restored.payload["silent_s"]) == ("link_restored", 4.0)
    assert recovered.payload["event"] == "recovered"
    assert feed.overdue(5.0) == []  # heard at 4.0


def test_the_feed_files_commands_under_their_rov_only() -> None:
    feed = OperatorFeed("s", {"rov": 3}, {"rov": 0.5}, {"rov": 2.0})
    entry = feed.command(keys.rov_cmd("s", 3, keys.Command.CANCEL), b"x", {"ok": True}, 1.0)
    assert entry is not None
    assert entry.key == keys.rov_commands("s", 3)
    assert entry.payload == {"command": "cancel", "payload": b"x", "reply": {"ok": True},
                             "t": 1.0}  # fmt: skip
    assert feed.command(keys.rov_cmd("s", 4, keys.Command.CANCEL), b"", {}, 1.0) is None
