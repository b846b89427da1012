"""ufvm.study.analysis: the results folder command line and summary loading the case analysis
scripts share (cases/*/analysis.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ufvm.study.analysis import command_line, load_results, parse_results, provenance_line, read_summary

ROOT = Path(__file__).resolve().parents[2]
TG = ROOT / "cases" / "taylor_green" / "study.toml"


def _summary(folder: Path, runs: list[dict], command: list[str], quick: bool) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "summary.json").write_text(json.dumps({"study_file": str(TG), "quick": quick, "commit": "abc1234",
                                                     "command": command, "runs": runs}))
    return folder


def test_missing_results_name_the_command_that_makes_them(tmp_path):
    with pytest.raises(SystemExit, match=r"no study results at .*summary.json: run `ufvm study cases/x.toml --quick` first"):
        load_results(tmp_path / "none", "cases/x.toml", quick=True)
    assert read_summary(tmp_path) is None
    f = _summary(tmp_path / "empty", [], ["ufvm", "study", str(TG)], False)
    with pytest.raises(SystemExit, match="no finished runs"):
        load_results(f)


def test_results_load_the_study_as_it_ran(tmp_path):
    """The --set values and --quick of summary.json's command give the runs' cases."""
    cmd = ["ufvm", "study", str(TG), "--set=case.time.end=0.5", "--quick"]
    f = _summary(tmp_path / "res", [{"name": "hex_16", "metrics": {"error": 1e-3}}], cmd, True)
    res = load_results(f)
    assert res.quick and res.summary_file == f / "summary.json"
    assert list(res.plans) == ["hex_8", "hex_16", "hex_32"]  # the quick plan
    (run,) = res.runs
    case = res.case(run)
    assert case["time"]["end"] == 0.5 and case["mesh"]["params"]["nx"] == 16
    p = res.provenance("cases/x/analysis.py", ["res", "--out", "o"])
    assert p == {"command": "python cases/x/analysis.py res --out o", "study_command": " ".join(cmd),
                 "study_commit": "abc1234", "study_summary": str(f / "summary.json")}


def test_parse_results_defaults_to_the_study_folders(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _summary(tmp_path / "results" / "tg_quick", [{"name": "hex_8"}], ["ufvm", "study", str(TG), "--quick"], True)
    a, res = parse_results("d", study="s.toml", name="tg", argv=["--quick"], stem_help="stem")
    assert res.folder == Path("results/tg_quick") and a.out == Path("results/tg_quick") and a.stem is None
    a, res = parse_results("d", study="s.toml", name="tg", argv=["results/tg_quick", "--out", "x"])
    assert a.out == Path("x") and not hasattr(a, "stem")
    with pytest.raises(SystemExit, match="run `ufvm study s.toml` first"):
        parse_results("d", study="s.toml", name="tg", argv=[])


def test_command_and_provenance_line():
    assert command_line("cases/a.py", []) == "python cases/a.py"
    assert provenance_line("python a.py", "0123456789", ["r/summary.json", "q"]) == \
        "Made by `python a.py` at commit `0123456` from the results of `r/summary.json`, `q`"
