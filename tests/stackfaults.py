"""Fault injection into a running stack (``ros2 run avgen_bringup stack``), shared by test_stack's
quick kill test and test_faults' long campaigns.

- :class:`StackRun`: the stack as a process whose output is read as it comes (the lifecycle
  manager's events: ``<node>: re-activated``...), interrupted with SIGINT when a campaign is done.
- :class:`EpisodeWatch`: a probe on /avgen/episode, so that a kill lands at a chosen step of a
  running episode, and so that every episode that ran is known independently of the stack.
- :func:`kill_campaign`: SIGKILL nodes in a given order, each at a random step of an episode,
  and wait (bounded) until the manager has re-activated it: survived, a crash (given up,
  could not be re-activated) or a hang (neither within the bound).
- :func:`episode_tally`: every episode once, by how it ended.
- :func:`check_kill_campaign`: the whole test (the quick one and the long one differ in kills).
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from rosgraph import Probe

from avgen_msgs.msg import EpisodeStatus
from avgen_ros import qos

ROOT = Path(__file__).resolve().parents[1]
ROS2 = ROOT / "tools" / "bin" / "ros2"
NODE_TYPES = ("sim_node", "occupancy_node", "acoustic_node", "planner_node", "policy_node", "navigator_node")
COMPLETED = ("success", "wrong_stop", "max_steps")  # the episode ran to its own end
FAULT_REASONS = ("restarted mid-episode",)  # a failure named after the fault that caused it
HANG_REASONS = ("timeout after", "no FindSound result")  # a wait that ran out: must never happen


class StackRun:
    """The stack as a process; ``lines`` fills while it runs."""

    def __init__(self, args: list[str], out: Path, env: dict[str, str] | None = None) -> None:
        self.out = out
        self.proc = subprocess.Popen(
            [str(ROS2), "run", "avgen_bringup", "stack", "--out", str(out), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
            env={**os.environ, **(env or {})},
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def count(self, text: str) -> int:
        return sum(text in line for line in list(self.lines))

    def finish(self, timeout: float, interrupt: bool = False) -> int:
        """Wait for the end (after SIGINT with ``interrupt``); SIGKILL and AssertionError if it hangs."""
        if interrupt and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
            self._reader.join(5)
            raise AssertionError(f"the stack hung (> {timeout:.0f} s):\n{self.tail()}\n{logs(self.out)}") from None
        self._reader.join(5)
        return code

    def tail(self, n: int = 60) -> str:
        return "\n".join(self.lines[-n:])

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def logs(out: Path) -> str:
    return "\n".join(f"--- {p.name}\n{p.read_text()[-1500:]}" for p in sorted((out / "logs").glob("*.log")))


class EpisodeWatch:
    """The latest /avgen/episode status, and every episode id seen running."""

    def __init__(self) -> None:
        self.probe = Probe("fault_watch")
        self.status: EpisodeStatus | None = None
        self.seen: set[str] = set()
        self.probe.node.create_subscription(EpisodeStatus, "/avgen/episode", self._on_status, qos.COMMAND)

    def _on_status(self, msg: EpisodeStatus) -> None:
        self.status = msg
        if msg.state == EpisodeStatus.STATE_RUNNING:
            self.seen.add(msg.episode_id)

    def at_step(self, step: int, timeout: float, alive) -> EpisodeStatus | None:
        """The running episode's status once it is at ``step`` or later (None: not within ``timeout``)."""

        def there() -> bool:
            s = self.status
            return not alive() or (s is not None and s.state == EpisodeStatus.STATE_RUNNING and s.step >= step)

        self.probe.spin_until(there, timeout)
        s = self.status
        return s if alive() and s is not None and s.state == EpisodeStatus.STATE_RUNNING and s.step >= step else None

    def close(self) -> None:
        self.probe.close()


def node_pids(executable: str) -> list[int]:
    """Processes of ``executable`` on this test's ROS domain (other test runs use other domains)."""
    domain = f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}".encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().split(b"\0")
            environ = (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if any(arg.endswith(f"/{executable}".encode()) for arg in cmdline[:2]) and domain in environ:
            pids.append(int(entry.name))
    return pids


@dataclass
class Kill:
    victim: str
    episode_id: str
    step: int
    outcome: str = "hang"  # survived, crash or hang
    recovery_s: float = float("nan")


@dataclass
class Campaign:
    kills: list[Kill] = field(default_factory=list)
    stall: str = ""  # the graph's state when no episode progressed any more

    def summary(self) -> str:
        c = Counter(k.outcome for k in self.kills)
        return f"node kills: {len(self.kills)} survived: {c['survived']} crashes: {c['crash']} hangs: {c['hang']}"

    def per_node(self) -> str:
        parts = []
        for name in NODE_TYPES:
            mine = [k for k in self.kills if k.victim == name]
            if mine:
                worst = max(k.recovery_s for k in mine)
                ok = sum(k.outcome == "survived" for k in mine)
                parts.append(f"{name} {ok}/{len(mine)} (recovery <= {worst:.1f} s)")
        return "node kills by type: " + ", ".join(parts)


def graph_state() -> str:
    """What each node reports (/diagnostics: state, input rates, warnings) and who publishes and
    subscribes the loop's topics: to tell which node stopped hearing which input."""
    out = []
    for args in (
        ["run", "avgen_bringup", "monitor", "--once", "--nodes", "6", "--timeout", "10"],
        *(  # --no-daemon: a daemon started here would outlive the test
            ["topic", "info", "-v", "--no-daemon", t]
            for t in ("/avgen/occupancy", "/odom", "/avgen/action", "/avgen/waypoint")
        ),
    ):
        try:
            r = subprocess.run([str(ROS2), *args], capture_output=True, text=True, timeout=40)
            out.append(f"$ ros2 {' '.join(args)}\n{r.stdout[-4000:]}{r.stderr[-500:]}")
        except subprocess.TimeoutExpired:
            out.append(f"$ ros2 {' '.join(args)}: no answer within 40 s")
    return "\n".join(out)


def schedule(per_node: int, rng: random.Random, nodes: tuple[str, ...] = NODE_TYPES) -> list[str]:
    """Each node type ``per_node`` times, shuffled."""
    order = [n for n in nodes for _ in range(per_node)]
    rng.shuffle(order)
    return order


def kill_campaign(
    run: StackRun,
    watch: EpisodeWatch,
    victims: list[str],
    rng: random.Random,
    max_steps: int,
    recover_timeout: float = 120.0,
    episode_timeout: float = 180.0,
) -> Campaign:
    """SIGKILL each of ``victims`` in turn at a random step of a running episode, waiting for its
    re-activation before the next. Stops early if the stack ends or no episode runs any more."""
    campaign = Campaign()
    alive = lambda: run.proc.poll() is None  # noqa: E731
    for victim in victims:
        step = rng.randint(1, max(1, max_steps - 3))
        status = watch.at_step(step, episode_timeout, alive)
        if status is None:
            campaign.stall = graph_state() if alive() else ""
            break  # the stack ended or stalled: the caller's checks say which
        pids = node_pids(victim)
        if not pids:
            break
        before = run.count(f"{victim}: re-activated")
        kill = Kill(victim, status.episode_id, int(status.step))
        campaign.kills.append(kill)
        t0 = time.monotonic()
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        watch.status = None  # the next kill waits for a status sent after this one (a dead sim's last one is stale)
        gave_up = re.compile(rf"^{victim}: (could not be re-activated|.*not restarting)")
        while time.monotonic() - t0 < recover_timeout and alive():
            if run.count(f"{victim}: re-activated") > before:
                kill.outcome, kill.recovery_s = "survived", time.monotonic() - t0
                break
            if any(gave_up.match(line) for line in list(run.lines)):
                kill.outcome = "crash"
                break
            watch.probe.spin_until(lambda: False, 0.1)
        if kill.outcome != "survived":
            break
    return campaign


@dataclass
class Tally:
    rows: list[dict]

    @property
    def completed(self) -> list[dict]:
        return [r for r in self.rows if r["reason"] in COMPLETED]

    @property
    def by_fault(self) -> list[dict]:
        return [r for r in self.rows if any(f in r["reason"] for f in FAULT_REASONS)]

    @property
    def hung(self) -> list[dict]:
        return [r for r in self.rows if any(h in r["reason"] for h in HANG_REASONS) or not r["reason"]]

    @property
    def interrupted(self) -> list[dict]:
        return [r for r in self.rows if r["reason"] == "interrupted"]

    def summary(self) -> str:
        failed = len(self.rows) - len(self.completed) - len(self.interrupted) - len(self.hung)
        return (
            f"episodes: {len(self.rows)} completed: {len(self.completed)} failed (named reason): {failed} "
            f"ended by a fault: {len(self.by_fault)} interrupted at the end: {len(self.interrupted)} "
            f"hangs: {len(self.hung)}"
        )


def episode_tally(rows: list[dict], seen: set[str]) -> Tally:
    """Checks that every episode that ran (seen on /avgen/episode) is a row exactly once."""
    ids = Counter(r["episode_id"] for r in rows)
    twice = [i for i, n in ids.items() if n > 1]
    assert not twice, f"episodes counted twice: {twice}"
    missing = sorted(seen - set(ids))
    assert not missing, f"episodes that ran but are not in the summary: {missing}"
    return Tally(rows)


def wait_for_episode_end(run: StackRun, timeout: float) -> None:
    """Until the stack prints the end of one more episode (so the last one is not interrupted)."""
    before = sum(line.startswith("episode ") for line in list(run.lines))
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and run.proc.poll() is None:
        if sum(line.startswith("episode ") for line in list(run.lines)) > before:
            return
        time.sleep(0.1)


LOOP_NODES = ("occupancy_node", "acoustic_node", "planner_node", "policy_node")  # the episode survives them


def check_kill_campaign(
    checkpoint: Path, out: Path, per_node: int, seed: int, max_steps: int, split: str, start: int, record, label: str
) -> None:
    """Each node type SIGKILLed ``per_node`` times at random steps of running episodes (one stack
    run, one kill at a time); the summary lines go to ``record("fault summary", line)``.

    Every kill is survived (the node re-activated within the bound), every episode that ran is
    counted once, none ends by a timeout, an episode whose only faults were kills of loop nodes
    (perception, planner, policy) runs to its own end, and one that lost its sim or navigator
    says so."""
    rng = random.Random(seed)
    victims = schedule(per_node, rng)
    watch = EpisodeWatch()
    args = ["--episodes", str(10 * len(victims) + 10), "--split", split, "--start", str(start)]
    args += ["--checkpoint", str(checkpoint), "--no-pictures", "--episode-timeout", "120"]
    run = StackRun([*args, "--param", f"sim_node:sim.max_steps={max_steps}"], out)
    try:
        campaign = kill_campaign(run, watch, victims, rng, max_steps, recover_timeout=90)
        wait_for_episode_end(run, 120)
        code = run.finish(120, interrupt=True)
    finally:
        run.kill()
        watch.close()
    record("fault summary", f"{label}{campaign.summary()}")
    record("fault summary", f"{label}{campaign.per_node()}")
    report = json.loads((out / "episodes.json").read_text())
    tally = episode_tally(report["rows"], watch.seen)
    record("fault summary", f"{label}{tally.summary()}")
    detail = f"{campaign.kills}\n{run.tail()}\n{logs(out)}"
    assert len(campaign.kills) == len(victims), f"the campaign stopped early\n{campaign.stall}\n{detail}"
    assert all(k.outcome == "survived" for k in campaign.kills), detail
    assert code == 130, detail  # interrupted by us, not failed
    assert not tally.hung, (tally.hung, detail)
    assert len(tally.interrupted) <= 1, detail
    deaths = Counter(e.partition(": ")[0] for e in report["restarts"] if "killed by signal SIGKILL" in e)
    assert deaths == Counter(k.victim for k in campaign.kills), (deaths, detail)
    reasons = {r["episode_id"]: r["reason"] for r in report["rows"]}
    for episode, kills in group_by_episode(campaign.kills).items():
        reason = reasons.get(episode, "")
        if reason == "interrupted":
            continue
        victims_here = {k.victim for k in kills}
        if victims_here <= set(LOOP_NODES):
            assert reason in COMPLETED, (episode, victims_here, reason)  # recovered and ran to its end
        else:
            assert "restarted mid-episode" in reason, (episode, victims_here, reason)


def group_by_episode(kills: list[Kill]) -> dict[str, list[Kill]]:
    out: dict[str, list[Kill]] = {}
    for k in kills:
        out.setdefault(k.episode_id, []).append(k)
    return out
