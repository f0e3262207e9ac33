"""The monitor's table from DiagnosticStatus messages."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from avgen_bringup.monitor import row, table


def status(name: str, level: int, message: str, **values: str) -> DiagnosticStatus:
    kv = [KeyValue(key=k.replace("_", " "), value=v) for k, v in values.items()]
    return DiagnosticStatus(level=bytes([level]), name=name, message=message, values=kv)


def test_a_row_shows_the_busiest_input_the_warnings_and_the_nodes_own_values():
    s = status("/policy_node", 1, "2 warnings (dropped inputs) in the last 1.0 s", state="active", warnings="7")
    s.values += [
        KeyValue(key="/avgen/audio rate Hz", value="9.5"),
        KeyValue(key="/avgen/audio latency ms", value="0.40 mean, 1.10 max"),
        KeyValue(key="/avgen/audio messages", value="95"),
        KeyValue(key="/odom rate Hz", value="12.0"),
        KeyValue(key="/odom latency ms", value="0.05 mean, 0.09 max"),
        KeyValue(key="decisions", value="12"),
    ]
    r = row(s)
    assert r["level"] == "WARN" and r["warnings"] == "7"
    assert r["input"] == "/odom 12.0 Hz, 0.05 mean, 0.09 max"
    assert r["values"] == "decisions: 12"


def test_the_table_has_one_aligned_line_per_node_sorted():
    rows = [row(status("/sim_node", 0, "active")), row(status("/acoustic_node", 2, "configure failed: size is even"))]
    lines = table(rows).splitlines()
    assert lines[0].split()[:3] == ["node", "level", "message"]
    assert lines[1].startswith("/acoustic_node") and "ERROR" in lines[1] and lines[2].startswith("/sim_node")
    assert lines[1].index("ERROR") == lines[2].index("OK")
    assert table([]) == "no node has reported on /diagnostics yet"
