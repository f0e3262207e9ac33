"""`ros2 param describe` against a real acoustic_node, with ros2cli's (ros2param) output format.

The node runs as a user starts it (`ros2 run`); the commands run as separate processes,
concurrently. Every wait is bounded: the commands wait for the node (`--spin-time`) and go on as
soon as it is discovered.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rosgraph import NodeProcess, ros2_all

from avgen_ros2cli.api.params import describe_lines

pytestmark = pytest.mark.dds

DESCRIBED = ["heartbeat_period", "sample_rate", "acoustic.size"]
SPIN = "15"  # --spin-time: the most a command waits for the node (it goes on once it is found)


def blocks(stdout: str) -> dict[str, list[str]]:
    """Each parameter's lines after its `Parameter name:` line, by name, in printed order."""
    out: dict[str, list[str]] = {}
    for line in stdout.splitlines():
        if line.startswith("Parameter name: "):
            current = out.setdefault(line.removeprefix("Parameter name: "), [])
        else:
            current.append(line)
    return out


def test_describe_lines_follow_ros2param():
    """Description only when set, `Constraints:` always, then read-only, the first range (step
    only when nonzero), additional constraints; integer ranges print ints."""
    bare = ParameterDescriptor(name="x", type=ParameterType.PARAMETER_STRING_ARRAY)
    assert describe_lines(bare) == ["Parameter name: x", "  Type: string array", "  Constraints:"]
    full = ParameterDescriptor(
        name="n",
        type=ParameterType.PARAMETER_INTEGER,
        description="a count",
        read_only=True,
        dynamic_typing=True,  # ros2param does not print it
        additional_constraints="odd",
        integer_range=[IntegerRange(from_value=1, to_value=9, step=2)],
    )
    assert describe_lines(full) == [
        "Parameter name: n",
        "  Type: integer",
        "  Description: a count",
        "  Constraints:",
        "    Read only: true",
        "    Min value: 1",
        "    Max value: 9",
        "    Step: 2",
        "    Additional constraints: odd",
    ]
    ranged = ParameterDescriptor(
        name="d", type=ParameterType.PARAMETER_DOUBLE, floating_point_range=[FloatingPointRange(from_value=0.5)]
    )
    assert describe_lines(ranged)[-2:] == ["    Min value: 0.5", "    Max value: 0.0"]


def test_describe_acoustic_node(tmp_path: Path):
    node = NodeProcess("avgen_perception", "acoustic_node", log_dir=tmp_path)
    try:
        good, undeclared, no_node = ros2_all(
            [
                ["param", "describe", "--spin-time", SPIN, "/acoustic_node", *DESCRIBED],
                ["param", "describe", "--spin-time", SPIN, "acoustic_node", "heartbeat_period", "no_such_param"],
                ["param", "describe", "--spin-time", "1", "/no_such_node", "heartbeat_period"],
            ]
        )
    finally:
        node.stop()
    assert good.returncode == 0, good.stdout + good.stderr + node.log()
    described = blocks(good.stdout)
    assert list(described) == DESCRIBED, good.stdout
    heartbeat = described["heartbeat_period"]
    assert heartbeat[0] == "  Type: double"
    assert heartbeat[1].startswith("  Description: ") and "heartbeat" in heartbeat[1]
    # A floating-point range 0.01 .. 60.0 with step 0: Min / Max and no Step line.
    assert heartbeat[2:] == ["  Constraints:", "    Min value: 0.01", "    Max value: 60.0"], good.stdout
    for name in ("sample_rate", "acoustic.size"):
        lines = described[name]
        assert lines[0] == "  Type: integer", good.stdout
        assert lines[1].startswith("  Description: ") and len(lines[1]) > len("  Description: "), good.stdout
        assert lines[2] == "  Constraints:", good.stdout
    # The node answers no descriptor when a name is undeclared: ros2cli prints nothing (exit 0);
    # here it is one line on stderr naming it, exit 1.
    assert (undeclared.returncode, undeclared.stdout) == (1, ""), undeclared.stdout + undeclared.stderr
    assert undeclared.stderr.strip() == "Parameter not declared: no_such_param"
    assert (no_node.returncode, no_node.stdout, no_node.stderr.strip()) == (1, "", "Node not found")
