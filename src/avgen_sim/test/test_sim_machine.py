"""The machine description that ``make test``'s header and every benchmark's JSON carry."""

from __future__ import annotations

import json

from avgen_sim import machine

AMD = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 7B13
flags\t\t: fpu avx avx2
"""


def test_cpu_model_is_read_from_cpuinfo():
    assert machine.cpu_model(AMD) == "AMD EPYC 7B13"
    # no model name (some VMs, other architectures): something non-empty still names the machine
    assert machine.cpu_model("processor\t: 0\n")


def test_description_names_cpu_cores_and_the_numeric_libraries():
    info = machine.describe()
    json.dumps(info)  # goes into benchmark JSON as it is
    assert info["cores"] >= 1 and info["cpu"] == machine.cpu_model()
    assert info["torch"]["cpu_capability"]  # ATen's kernel family: AVX512 on a Xeon, AVX2 on an EPYC
    line = machine.summary(info)
    for part in (info["cpu"], f"{info['cores']} cores", info["numpy"], info["torch"]["version"], info["numpy_blas"]):
        assert part in line


def test_summary_without_torch():
    info = {**machine.describe(), "torch": None}
    assert "torch" not in machine.summary(info)
