"""A newcomer's first ``umci swarm``: a fresh virtual environment, numba's cache empty.

    python bench/cold_start.py [--duration 120] [--scenario FILE] [--pack] [--keep]

Builds a virtual environment in a temporary directory, installs this checkout into it
(``pip install --no-cache-dir``: nothing from pip's cache, so nothing compiled by an
earlier run either), checks that numba's cache of the image coder is empty there, and
runs ``umci swarm --duration D --json`` from it, as the README's main job does. It
prints what the swarm said on the terminal (each line with the seconds since the
command), then per ROV the seconds from the command to its first status and its first
whole image and the images delivered, the kernels' compile time, and the targets
(every ROV's status within 20 s of the command, images from every ROV before the end).
Last, how long a second process takes to load the now warm cache.

It downloads the dependencies (a few hundred MB) and takes about 5 minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from processes import free_port

ROOT = Path(__file__).resolve().parent.parent
#: The issue's targets.
FIRST_STATUS_TARGET_S = 20.0


def build(venv: Path) -> float:
    """A fresh venv with this checkout installed (not editable); seconds it took."""
    started = time.monotonic()
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "install", "--no-cache-dir", str(ROOT)], check=True)
    return time.monotonic() - started


def numba_cache_files(venv: Path) -> list[str]:
    """numba's index files for the installed coder (none, in a fresh venv)."""
    code = "from umci.codecs import compiled; print(compiled.cache().directory)"
    out = subprocess.run(
        [str(venv / "bin" / "python"), "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env=environment(),
        cwd=venv,
    )
    directory = Path(out.stdout.strip())
    return sorted(p.name for p in directory.glob("*.nbi")) if directory.is_dir() else []


def environment() -> dict[str, str]:
    """This environment without what would let the run find a cache or this checkout."""
    env = dict(os.environ)
    for name in ("NUMBA_CACHE_DIR", "PYTHONPATH", "VIRTUAL_ENV"):
        env.pop(name, None)
    return env


def run_swarm(
    venv: Path, duration: float, scenario: Path | None, extra: list[str]
) -> tuple[dict[str, Any], float]:
    """``umci swarm`` (with ``extra`` arguments) from the venv; its report and its wall
    time. Its stderr is echoed with the seconds since the command."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    args = [str(venv / "bin" / "umci"), "swarm", "--duration", f"{duration:g}", "--json"]
    args += ["--listen", endpoint, "--logs", str(venv.parent / "logs"), *extra]
    if scenario is not None:
        args.insert(2, str(scenario.resolve()))
    started = time.monotonic()
    proc = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=environment(),
        cwd=venv.parent,
    )

    def echo() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            print(f"  [{time.monotonic() - started:6.1f} s] {line.rstrip()}", flush=True)

    echoing = threading.Thread(target=echo, daemon=True)
    echoing.start()
    assert proc.stdout is not None
    out = proc.stdout.read()  # the report; stderr is the echo's alone
    proc.wait()
    echoing.join(timeout=5)
    wall = time.monotonic() - started
    if proc.returncode != 0:
        raise SystemExit(f"umci swarm exited {proc.returncode}")
    report: dict[str, Any] = json.loads(out)
    return report, wall


def warm_load(venv: Path) -> float:
    """What a process takes to warm the coder up from the warm cache (seconds)."""
    out = subprocess.run(
        [str(venv / "bin" / "python"), "-m", "umci.codecs.warm_up"],
        capture_output=True,
        text=True,
        check=True,
        env=environment(),
        cwd=venv,
    )
    done = json.loads(out.stdout.splitlines()[-1])
    assert done["compiled"] is False, done
    return float(done["seconds"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120.0)
    parser.add_argument("--scenario", type=Path, help="scenario file (default: the embedded)")
    parser.add_argument("--keep", action="store_true", help="keep the venv and the logs")
    parser.add_argument(
        "--pack", action="store_true", help="umci swarm --pack: the nodes in one process per core"
    )
    args = parser.parse_args()
    extra = ["--pack"] if args.pack else []
    work = Path(tempfile.mkdtemp(prefix="umci-cold-"))
    venv = work / "venv"
    print(f"building a fresh venv in {venv} (pip install --no-cache-dir {ROOT}) ...", flush=True)
    print(f"  built in {build(venv):.0f} s", flush=True)
    cached = numba_cache_files(venv)
    print(f"numba cache of the coder before the run: {len(cached)} index files", flush=True)
    if cached:
        raise SystemExit("the fresh venv already has a numba cache: not a cold start")
    print(f"umci swarm --duration {args.duration:g} --json {' '.join(extra)}:", flush=True)
    report, wall = run_swarm(venv, args.duration, args.scenario, extra)
    print(f"\n{report['scenario']}: {wall:.1f} s in all (the command's wall time)")
    print(
        f"kernels: compiled={report['codec_compiled']} in {report['codec_warm_up_s']} s "
        f"(the nodes ran meanwhile, without images); warm load afterwards: {warm_load(venv):.2f} s"
    )
    print(f"{'ROV':<10} {'hops':>4} {'first status s':>15} {'first image s':>14} {'images':>7}")
    statuses_ok = images_ok = True
    for name, rov in report["rovs"].items():
        first_status, first_image = rov["first_status_s"], rov["first_image_s"]
        statuses_ok &= first_status is not None and first_status <= FIRST_STATUS_TARGET_S
        images_ok &= rov["images_delivered"] > 0
        print(
            f"{name:<10} {rov['hops']:>4} {_seconds(first_status):>15} "
            f"{_seconds(first_image):>14} {rov['images_delivered']:>7}"
        )
    print(
        f"targets: every first status within {FIRST_STATUS_TARGET_S:g} s of the command: "
        f"{'yes' if statuses_ok else 'NO'}; images from every ROV: "
        f"{'yes' if images_ok else 'NO'}; children's CPU {report['cpu_fraction']:.0%} of the cores"
    )
    if args.keep:
        print(f"kept: {work}")
    else:
        shutil.rmtree(work, ignore_errors=True)


def _seconds(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


if __name__ == "__main__":
    main()
