"""NodeHealth: rates and latencies per input over a window, warnings counted by cause (bounded),
and the level a monitor shows."""

from __future__ import annotations

from avgen_ros.health import ERROR, OK, WARN, NodeHealth


def test_rates_latencies_and_windows():
    h = NodeHealth(now=0.0)
    for _ in range(20):
        h.message("/avgen/audio", 0.002)
    h.message("/odom", 0.010)
    r = h.report(2.0, "active")
    assert r.level == OK and r.message == "active"
    assert r.values["/avgen/audio rate Hz"] == "10.0" and r.values["/odom rate Hz"] == "0.5"
    assert r.values["/avgen/audio latency ms"] == "2.00 mean, 2.00 max"
    assert r.values["/odom latency ms"] == "10.00 mean, 10.00 max"
    r2 = h.report(3.0, "active")  # a new window: nothing arrived in it
    assert r2.values["/avgen/audio rate Hz"] == "0.0" and r2.values["/avgen/audio messages"] == "20"


def test_warnings_raise_the_level_for_their_window_only_and_name_the_commonest_cause():
    h = NodeHealth(now=0.0)
    for _ in range(3):
        h.refused("depth image dropped: encoding rgb8")
    h.refused("odometry dropped: NaN pose")
    r = h.report(1.0, "active")
    assert r.level == WARN and r.message.startswith("4 warnings")
    assert r.values["warnings"] == "4" and r.values["most frequent warning"] == "3 x depth image dropped: encoding rgb8"
    r = h.report(2.0, "active")
    assert r.level == OK and r.values["warnings"] == "4"  # the total stays, the level recovers


def test_causes_are_bounded_and_failures_and_states_are_reported():
    h = NodeHealth(now=0.0)
    for i in range(10 * NodeHealth.MAX_CAUSES):
        h.refused(f"stamp {i} went backwards")  # a value in every text
    assert len(h.causes) <= NodeHealth.MAX_CAUSES + 1
    assert h.refused_total == 10 * NodeHealth.MAX_CAUSES
    r = h.report(1.0, "unconfigured", failure="configure failed: /nowhere/model.pt: no such file")
    assert r.level == ERROR and "no such file" in r.message
    assert h.report(2.0, "inactive").message == "inactive"
