# SPDX-License-Identifier: Apache-2.0
"""A run's bag read once, for the summary, the compared series and the camera strip.

After a run the main job asks the bag for a dozen topics. Each BagReader pass parses
every chunk of the file in Python, whatever the topics asked for, so reading the bag
once per question cost the runner most of its CPU after a run (10 passes of a 72 s run's
30,000 messages). RunBag reads it in one pass, keeps each topic's raw messages, and
decodes a topic the first time it is asked for.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rov_bag_tools.bagio import BagReader, Message


class RunBag:
    """Every message of a bag in memory, per topic; decoded on first use."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._raw: dict[str, list[Message]] = {}
        self._decoded: dict[str, list[tuple[float, Any]]] = {}
        with BagReader(self.path) as reader:
            for msg in reader.messages():
                self._raw.setdefault(msg.topic, []).append(msg)
            self._decode = reader.decode    # the typestore outlives the open files

    @classmethod
    def of(cls, bag: str | Path | RunBag) -> RunBag:
        """Return the bag read once: itself where it already is."""
        return bag if isinstance(bag, RunBag) else cls(bag)

    @property
    def topics(self) -> list[str]:
        """The topics that have messages, in the order of their first message."""
        return list(self._raw)

    def decoded(self, topic: str) -> list[tuple[float, Any]]:
        """Return (receive time s, message) of one topic."""
        if topic not in self._decoded:
            self._decoded[topic] = [(m.stamp_ns * 1e-9, self._decode(m))
                                    for m in self._raw.get(topic, [])]
        return self._decoded[topic]

    def ending(self, *suffixes: str) -> list[tuple[float, Any]]:
        """Return (receive time s, message) of the topics ending in any of the suffixes."""
        names = [name for name in self._raw if name.endswith(suffixes)]
        if len(names) == 1:
            return self.decoded(names[0])
        return sorted((item for name in names for item in self.decoded(name)),
                      key=lambda item: item[0])
