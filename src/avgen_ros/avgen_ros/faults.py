"""Message fault injection: a TEST HOOK, off unless the environment variable ``AVGEN_FAULTS`` is set.

  AVGEN_FAULTS=drop:0.1,dup:0.05,delay:0.1,delay_ms:50,seed:3 ros2 run avgen_bringup stack ...

Every subscription a node makes through :meth:`avgen_ros.lifecycle.LifecycleNode.subscribe`
passes each incoming message through :meth:`Faults.fate` before its callback: a share ``drop`` of
them is never delivered, a share ``dup`` is delivered twice, a share ``delay`` is held back for
``delay_ms`` milliseconds of wall clock (and so may overtake or be overtaken by later messages).
This is how the fault tests exercise the real graph: the same processes, topics and QoS, with the
losses, repeats and reordering a flaky network or a loaded DDS would cause, injected where the
node receives them (a relay between the nodes would be a different graph). The choices come from
a generator seeded by ``seed`` and the node's name, so a run can be repeated. ROS-free.
"""

from __future__ import annotations

import os
import random
import zlib
from dataclasses import dataclass, field

from avgen_common.errors import AvgenError

ENV = "AVGEN_FAULTS"
KEYS = ("drop", "dup", "delay", "delay_ms", "seed")

DELIVER, DROP, DUPLICATE, DELAY = "deliver", "drop", "duplicate", "delay"


class FaultSpecError(AvgenError, ValueError):
    """AVGEN_FAULTS is malformed: the node refuses to start, saying which part and why."""


@dataclass
class Faults:
    drop: float = 0.0
    dup: float = 0.0
    delay: float = 0.0
    delay_ms: float = 50.0
    seed: int = 0
    counts: dict[str, int] = field(default_factory=lambda: {DELIVER: 0, DROP: 0, DUPLICATE: 0, DELAY: 0})
    _rng: random.Random = field(default_factory=random.Random, repr=False)

    @property
    def active(self) -> bool:
        return self.drop > 0 or self.dup > 0 or self.delay > 0

    def seeded(self, name: str) -> Faults:
        """This spec with its generator seeded by ``seed`` and ``name`` (one stream per node)."""
        self._rng = random.Random(self.seed * 1_000_003 + zlib.crc32(name.encode()))
        return self

    def fate(self) -> str:
        """What happens to the next message: deliver, drop, duplicate or delay."""
        u = self._rng.random()
        if u < self.drop:
            what = DROP
        elif u < self.drop + self.dup:
            what = DUPLICATE
        elif u < self.drop + self.dup + self.delay:
            what = DELAY
        else:
            what = DELIVER
        self.counts[what] += 1
        return what

    def summary(self) -> str:
        c = self.counts
        total = sum(c.values())
        return (
            f"{total} messages: {c[DROP]} dropped, {c[DUPLICATE]} duplicated, "
            f"{c[DELAY]} delayed by {self.delay_ms:g} ms"
        )


def parse(text: str) -> Faults:
    """``drop:P,dup:P,delay:P,delay_ms:MS,seed:N`` (any subset; shares in 0..1, summing to at most 1)."""
    values: dict[str, float] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, sep, value = part.partition(":")
        key = key.strip()
        if not sep or key not in KEYS:
            raise FaultSpecError(f"{ENV}: '{part}' is not KEY:VALUE with KEY one of {', '.join(KEYS)}")
        try:
            values[key] = float(value)
        except ValueError:
            raise FaultSpecError(f"{ENV}: '{part}': {value!r} is not a number") from None
    shares = {k: values.get(k, 0.0) for k in ("drop", "dup", "delay")}
    if any(not 0.0 <= v <= 1.0 for v in shares.values()) or sum(shares.values()) > 1.0:
        raise FaultSpecError(f"{ENV}: drop, dup and delay are shares in 0..1 summing to at most 1, got {shares}")
    delay_ms = values.get("delay_ms", 50.0)
    if not 0.0 <= delay_ms <= 60_000.0:
        raise FaultSpecError(f"{ENV}: delay_ms must be in 0..60000, got {delay_ms:g}")
    return Faults(**shares, delay_ms=delay_ms, seed=int(values.get("seed", 0)))


def from_environment(name: str) -> Faults | None:
    """The node ``name``'s faults, or None when ``AVGEN_FAULTS`` is unset or injects nothing."""
    text = os.environ.get(ENV, "").strip()
    if not text:
        return None
    faults = parse(text)
    return faults.seeded(name) if faults.active else None
