"""Issue 38: every record carries its provenance (ndclf/provenance.py): the code's commit, the
dirty flag and the diff's hash over the code paths, the library versions, the CPU model, the
threads and torch's determinism flags; nothing naming a person or a host; a resumed run keeps
the provenance of its earlier parts."""

import getpass
import json
import socket
import subprocess

import pytest

from ndclf import provenance as prov
from ndclf.rl.records import read_result, write_run_record


def test_provenance_holds_code_versions_cpu_threads_and_determinism():
    p = prov.provenance()
    assert set(p) == {"code", "versions", "cpu", "threads", "torch_determinism"}
    assert set(p["versions"]) == {"python", "torch", "torchrl", "tensordict", "gymnasium",
                                  "numpy"}
    assert all(p["versions"][k] for k in ("python", "torch", "numpy"))
    assert p["cpu"]["model"] and p["cpu"]["machine"] and p["cpu"]["logical_cores"] >= 1
    assert isinstance(p["threads"]["torch"], int) and p["threads"]["torch"] >= 1
    assert set(p["torch_determinism"]) == {"deterministic_algorithms", "cudnn_deterministic",
                                           "cudnn_benchmark"}
    assert set(p["code"]) == {"commit", "dirty", "diff_sha256", "package"}
    text = json.dumps(p)
    for name in {socket.gethostname(), getpass.getuser()}:
        if len(name) >= 4:
            assert name not in text  # nothing that names a host or a person
    assert prov.provenance() == p and prov.provenance() is not p  # a fresh copy each time


def _git(root, *args):
    subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True)


def test_code_state_commit_dirty_flag_and_diff_hash(tmp_path):
    root = tmp_path / "repo"
    (root / "ndclf").mkdir(parents=True)
    (root / "ndclf" / "a.py").write_text("x = 1\n")
    (root / "results").mkdir()
    (root / "results" / "r.json").write_text("{}")
    _git(root, "init", "-q")
    _git(root, "add", "-A")
    _git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
    clean = prov.code_state(root)
    assert len(clean["commit"]) == 40 and clean["dirty"] is False
    assert clean["diff_sha256"] is None
    (root / "results" / "r.json").write_text('{"more": 1}')  # a study writing its results
    (root / "results" / "new.json").write_text("{}")
    assert prov.code_state(root)["dirty"] is False  # not code: the numbers do not depend on it
    (root / "ndclf" / "a.py").write_text("x = 2\n")
    one = prov.code_state(root)
    assert one["dirty"] is True and len(one["diff_sha256"]) == 64
    (root / "ndclf" / "a.py").write_text("x = 3\n")
    two = prov.code_state(root)
    assert two["dirty"] and two["diff_sha256"] != one["diff_sha256"]  # another diff
    (root / "ndclf" / "a.py").write_text("x = 1\n")
    (root / "ndclf" / "b.py").write_text("y = 1\n")  # an untracked module counts
    assert prov.code_state(root)["dirty"] is True
    assert prov.code_state(tmp_path / "not_a_repo")["commit"] is None


def test_a_resumed_run_keeps_the_provenance_of_its_earlier_parts(tmp_path, monkeypatch):
    meta = {"run": "r", "finished": False}
    write_run_record(tmp_path, [{"frames": 1}], meta)
    first = read_result(tmp_path)
    assert first["provenance"] == prov.provenance() and "provenance_before" not in first
    write_run_record(tmp_path, [{"frames": 1}, {"frames": 2}], meta)  # same process: one part
    assert "provenance_before" not in read_result(tmp_path)
    other = {**prov.provenance(), "code": {"commit": "b" * 40, "dirty": False,
                                           "diff_sha256": None, "package": None}}
    monkeypatch.setattr(prov, "provenance", lambda: json.loads(json.dumps(other)))
    write_run_record(tmp_path, [{"frames": 1}, {"frames": 3}], meta)  # resumed on other code
    rec = read_result(tmp_path)
    assert rec["provenance"] == other and rec["provenance_before"] == [first["provenance"]]
    commit = first["provenance"]["code"]["commit"]
    expected = [prov.commits_of({"provenance": first["provenance"]})[0], "bbbbbbb"]
    assert prov.commits_of({"result": rec}) == expected
    if commit:
        assert expected[0].startswith(commit[:7])


def test_a_run_resumed_from_a_record_without_provenance_says_so(tmp_path):
    (tmp_path / "result.json").write_text(json.dumps({"run": "r", "evals": [{"frames": 1}]}))
    write_run_record(tmp_path, [{"frames": 1}, {"frames": 2}], {"run": "r"})
    rec = read_result(tmp_path)
    assert rec["provenance_before"] == [{"code": None, "recorded": False}]
    assert prov.commits_of(rec)[0] == prov.UNRECORDED


@pytest.mark.parametrize("record, expected", [
    (None, ["unrecorded"]),
    ({"result": {}}, ["unrecorded"]),
    ({"provenance": {"code": {"commit": "a" * 40, "dirty": True, "diff_sha256": "c" * 64}}},
     ["aaaaaaa+dirty:cccccccc"]),
])
def test_commits_of(record, expected):
    assert prov.commits_of(record) == expected


_CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: {family}
model\t\t: 2
model name\t: AMD EPYC
stepping\t: 1
flags\t\t: fpu sse2 {flags}

processor\t: 1
cpu family\t: 99
model name\t: Other
"""


def _cpu_of(monkeypatch, tmp_path, family, flags):
    path = tmp_path / f"cpuinfo-{family}-{flags}"
    path.write_text(_CPUINFO.format(family=family, flags=flags))
    real = prov.Path

    def fake(p, *a):
        return real(path) if str(p) == "/proc/cpuinfo" else real(p, *a)
    monkeypatch.setattr(prov, "Path", fake)
    return {"model": prov.cpu_model(), **prov.cpu_identity()}


def test_cpu_identity_tells_two_cpus_of_one_model_name_apart(monkeypatch, tmp_path):
    zen4 = _cpu_of(monkeypatch, tmp_path, 25, "avx2 avx512f")
    zen5 = _cpu_of(monkeypatch, tmp_path, 26, "avx512f avx2")  # flags in another order
    zen5_noavx = _cpu_of(monkeypatch, tmp_path, 26, "avx2")
    # the first processor's block only; ints as /proc/cpuinfo gives them
    assert zen4["model"] == zen5["model"] == "AMD EPYC"
    assert (zen4["family"], zen4["model_number"], zen4["stepping"]) == (25, 2, 1)
    assert zen5["family"] == 26
    # the flags hash ignores their order and sees a missing one
    assert zen4["flags_sha256"] == _cpu_of(monkeypatch, tmp_path, 25, "avx512f avx2")[
        "flags_sha256"]
    assert zen5["flags_sha256"] != zen5_noavx["flags_sha256"]
    base = prov.provenance()
    a = {**base, "cpu": {**base["cpu"], **zen4}}
    b = {**base, "cpu": {**base["cpu"], **zen5}}
    c = {**base, "cpu": {**base["cpu"], **zen5_noavx}}
    assert prov.same_machine(a, a)
    assert not prov.same_machine(a, b)  # one model name, two families
    assert not prov.same_machine(b, c)  # one family, other ISA flags
    # a record from before the identity was recorded compares by its model name only
    legacy = {**base, "cpu": {k: base["cpu"][k] for k in ("model", "machine", "logical_cores")}}
    assert prov.same_machine(legacy, a) and prov.same_machine(b, legacy)
