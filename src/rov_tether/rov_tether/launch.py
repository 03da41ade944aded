# SPDX-License-Identifier: Apache-2.0
"""Start the relay from a runner or a test: start_relay(...) -> RelayHandle.

    relay = start_relay('outage', listen='127.0.0.1:0', forward='10.77.0.1:14550',
                        workdir=out_dir, netns='rov-t1', names=('telemetry', 'commands'))
    relay.listen            # ('127.0.0.1', 40123): where to send
    relay.restart_schedule()  # the profile's outages count from now
    relay.counters()        # the stats JSON, as written every 0.5 s
    relay.stop()            # SIGINT; returns the final stats

The relay runs as its own process (`tether_relay`, in a namespace with `netns`), so it
keeps its timing when the caller is busy, and stops by itself after `duration` s.
"""
from __future__ import annotations

from collections.abc import Sequence
import json
import os
from pathlib import Path
import re
import signal
import time
from typing import Any

from rov_common.processes import executable, Process

from rov_tether.profile import load, resolve

READY = re.compile(r'tether_relay ready \w+ listen=([\w.-]+):(\d+)')


class RelayHandle:
    """A running tether_relay: its address, its counters, its schedule, its stop."""

    def __init__(self, process: Process, stats_path: Path, trace_path: Path | None,
                 listen: tuple[str, int], profile_path: Path) -> None:
        self.process = process
        self.profile_path = profile_path
        self.stats_path = stats_path
        self.trace_path = trace_path
        self.listen = listen
        self.final: dict[str, Any] | None = None

    @property
    def listen_text(self) -> str:
        return f'{self.listen[0]}:{self.listen[1]}'

    def counters(self) -> dict[str, Any]:
        """Return the latest stats the relay wrote ({} before the first write)."""
        if self.final is not None:
            return self.final
        try:
            return json.loads(self.stats_path.read_text(encoding='utf-8'))
        except (OSError, ValueError):
            return {}

    def restart_schedule(self) -> float:
        """Start the outage schedule now; returns the wall time it was asked at."""
        asked = time.time()
        os.kill(self.process.pid, signal.SIGUSR1)
        return asked

    def switch_profile(self, profile: str) -> None:
        """Make the link behave like another profile from now on (SIGHUP re-reads it)."""
        _write_profile(self.profile_path, profile)
        os.kill(self.process.pid, signal.SIGHUP)

    def trace(self) -> list[dict[str, Any]]:
        """Return the packet trace so far (needs trace=True)."""
        if self.trace_path is None or not self.trace_path.exists():
            return []
        records = []
        for line in self.trace_path.read_text(encoding='utf-8').splitlines():
            try:
                records.append(json.loads(line))
            except ValueError:
                pass  # the line being written
        return records

    def alive(self) -> bool:
        return self.process.alive()

    def stop(self, timeout: float = 5.0) -> dict[str, Any]:
        """Stop the relay; return its final counters."""
        self.process.stop(timeout)
        self.final = None
        self.final = self.counters()
        return self.final


def _write_profile(path: Path, profile: str) -> None:
    source = resolve(profile).resolve()  # a preset name or a file; raises ProfileError
    name = load(str(source)).name
    path.write_text(f'extends: {source}\nname: {name}\n', encoding='utf-8')


def start_relay(profile: str, listen: str, forward: str, workdir: Path, *,
                mode: str = 'udp', names: Sequence[str] = ('forward', 'reverse'),
                netns: str | None = None, seed: int | None = None, trace: bool = False,
                trace_payload: bool = False, duration: float = 0.0, name: str = 'relay',
                env: dict[str, str] | None = None, ready_timeout: float = 15.0
                ) -> RelayHandle:
    """Start tether_relay and wait until it listens; raise RuntimeError if it does not."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    stats_path = workdir / f'{name}_stats.json'
    trace_path = workdir / f'{name}_trace.jsonl' if trace else None
    # The relay reads a file of its own, so that switch_profile() can rewrite it.
    profile_path = workdir / f'{name}_profile.yaml'
    _write_profile(profile_path, profile)
    argv = [executable('rov_tether', 'tether_relay'), '--profile', str(profile_path),
            '--listen', listen, '--forward', forward, '--mode', mode,
            '--names', ','.join(names), '--stats', str(stats_path)]
    if seed is not None:
        argv += ['--seed', str(seed)]
    if trace_path is not None:
        argv += ['--trace', str(trace_path)]
        if trace_payload:
            argv.append('--trace-payload')
    if duration > 0:
        argv += ['--duration', str(duration)]
    if netns:
        argv = ['ip', 'netns', 'exec', netns, *argv]
    process = Process(name, argv, workdir / f'{name}.log', env)
    deadline = time.monotonic() + ready_timeout
    while time.monotonic() < deadline:
        match = READY.search(process.output())
        if match:
            return RelayHandle(process, stats_path, trace_path,
                               (match.group(1), int(match.group(2))), profile_path)
        if not process.alive():
            break
        time.sleep(0.05)
    process.stop(2.0)
    raise RuntimeError(f'tether_relay did not start: {process.tail(800)}')
