"""examples/diagnosis/rerun_row.py: a committed study run, re-trained from its record's resolved
config (the first 2000 frames of the DCLF-shaped Dubins run at 0.99, seed 0), checked the way
that holds on any x86-64 machine (issue 38):

* same machine: the same short run twice gives bit-identical evaluations;
* across machines: the rerun's first evaluation is within a relative 1e-3 of the committed one
  and its criterion step within one evaluation (:func:`rerun.equivalent`; measured on an AMD
  EPYC against the committed row, recorded on another CPU: the first evaluation 1e-5 apart, the
  second 3.4e-3, so bit-for-bit equality with the committed row is not asserted);

and each check can fail: another seed's curve is neither identical nor within tolerance."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("rerun_row",
                                               ROOT / "examples" / "diagnosis" / "rerun_row.py")
rerun = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rerun)

ROW = ROOT / "results/dubins/runs/sac-dclf-g0.99"


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The committed row's config trained twice for 2000 frames (1000 of them with SAC updates):
    ``[(JSON line, evals rows), (JSON line, evals rows)]``."""
    out = []
    for i in range(2):
        folder = tmp_path_factory.mktemp(f"rerun{i}")
        mp = pytest.MonkeyPatch()
        mp.chdir(ROOT)
        mp.setenv("OMP_NUM_THREADS", "1")
        try:
            import io
            from contextlib import redirect_stdout
            buf = io.StringIO()
            with redirect_stdout(buf):
                code = rerun.main(["dubins", "sac-dclf-g0.99", "0", "--frames", "2000",
                                   "--out", str(folder), "--tolerance"])
        finally:
            mp.undo()
        line = json.loads(buf.getvalue().strip().splitlines()[-1])
        evals = next((folder / "dubins" / "sac-dclf-g0.99" / "seed0").rglob("evals.csv"))
        out.append((code, line, rerun._rows(evals, None)))
    return out


def test_the_same_run_twice_is_bit_identical(two_runs):
    (_, _, a), (_, _, b) = two_runs
    assert len(a) == 2 and [r["frames"] for r in a] == ["1000", "2000"]
    assert a == b  # every column but wall_time, as written


def test_a_committed_row_reproduces_within_the_cross_machine_tolerance(two_runs):
    code, line, rows = two_runs[0]
    assert code == 0  # --tolerance: the exit code says within tolerance
    assert line["run"] == "dubins/sac-dclf-g0.99/seed0" and line["frames"] == 2000
    assert line["evaluations_compared"] == 2
    assert line["within_tolerance"] is True
    assert line["first_eval_max_rel_diff"] <= rerun.RTOL
    check = rerun.equivalent(rows, rerun._rows(ROW / "seed0.csv", 2000))
    assert check["first_eval_within"] and check["criterion_within_one_eval"]


def test_another_seeds_curve_is_neither_identical_nor_within_tolerance(two_runs):
    rows = two_runs[0][2]
    other = rerun._rows(ROW / "seed1.csv", 2000)
    assert rows != other
    check = rerun.equivalent(rows, other)
    assert not check["first_eval_within"] and not check["within_tolerance"]


def test_equivalent_tolerances():
    """The first evaluation within RTOL passes, 2·RTOL fails; the criterion one evaluation
    apart passes, two apart fails; a prefix that has not met it matches a rerun meeting it at
    the last evaluation."""
    def curve(ret, success):
        return [{"frames": str(1000 * (i + 1)), "mean_return": str(r), "success_rate": str(s)}
                for i, (r, s) in enumerate(zip(ret, success))]
    base = curve([-100.0, -90, -80, -70], [0.1, 0.5, 0.9, 0.95])
    near = curve([-100.0 * (1 + 0.5e-3), -91, -80, -70], [0.1, 0.5, 0.9, 0.95])
    far = curve([-100.0 * (1 + 2e-3), -90, -80, -70], [0.1, 0.5, 0.9, 0.95])
    assert rerun.equivalent(near, base)["within_tolerance"]
    assert not rerun.equivalent(far, base)["first_eval_within"]
    late = curve([-100.0, -90, -80, -70], [0.1, 0.5, 0.6, 0.9])     # one evaluation later
    later = curve([-100.0, -90, -80, -70], [0.1, 0.5, 0.6, 0.7])    # not met: two later
    assert rerun.equivalent(late, base)["criterion_within_one_eval"]
    assert not rerun.equivalent(later, base)["criterion_within_one_eval"]
    assert rerun.equivalent(base[:3], curve([-100.0, -90], [0.1, 0.5]))[
        "criterion_within_one_eval"]


def test_equivalence_of_two_commits_writes_its_record(tmp_path, monkeypatch, capsys):
    """``--at A --at B --json``: the curves at both commits (here canned, one per commit folder)
    are compared bit for bit with each other; the record names the full commits, the pairs it
    covers with the commits stated for them, and says identical only when every curve is."""
    monkeypatch.chdir(ROOT)
    committed = rerun._rows(ROW / "seed0.csv", 2000)
    made = []
    monkeypatch.setattr(rerun, "_worktree",
                        lambda c, base: (c * 40, base / "code" / c, True))
    monkeypatch.setattr(rerun, "_drop_worktree", made.append)
    curves = {"a": committed, "b": committed}
    monkeypatch.setattr(rerun, "_train", lambda rec, out, frames, code: curves[code.name])
    path = tmp_path / "eq.json"
    argv = ["dubins", "sac-dclf-g0.99", "0", "--frames", "2000", "--out", str(tmp_path),
            "--at", "a", "--at", "b", "--json", str(path),
            "--covers", "sac-dclf-g0.99@a:sac-none-g0.99@b,c"]
    assert rerun.main(argv) == 0
    rec = json.loads(path.read_text())
    assert rec["kind"] == "equivalence" and rec["identical"] is True
    assert rec["commits"] == ["a" * 40, "b" * 40] and len(made) == 2  # worktrees removed
    assert rec["covers"] == [{"variant": "sac-dclf-g0.99", "variant_commits": ["a"],
                              "against": "sac-none-g0.99", "against_commits": ["b", "c"]}]
    assert "--out" not in rec["command"] and set(rec["provenance"]) >= {"code", "cpu"}
    curves["b"] = rerun._rows(ROW / "seed1.csv", 2000)  # the other commit gives another curve
    assert rerun.main(argv) == 1
    assert json.loads(path.read_text())["identical"] is False


def test_the_row_machine_check_reads_the_records_provenance():
    """``same_machine_as_row``: True for a row recorded on this kind of machine, False for one
    whose CPU family differs (bit-for-bit equality then says nothing), None without provenance."""
    from ndclf.provenance import provenance
    here = provenance()
    assert rerun._same_machine({"provenance": here}) is True
    assert rerun._same_machine({"result": {"provenance": here}}) is True
    other = {**here, "cpu": {**here["cpu"], "family": -1}}
    assert rerun._same_machine({"provenance": other}) is False
    assert rerun._same_machine({"config": {}}) is None
