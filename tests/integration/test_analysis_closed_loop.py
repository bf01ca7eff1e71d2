"""Identification of closed-loop data from the simulated pilot, and of recorded sessions."""

import numpy as np
import pytest

from hoexp.analysis import identify
from hoexp.errors import RecordingError
from hoexp.experiment.headless import headless_session
from hoexp.reports.pipeline import analyze_paths
from hoexp.reports.report import analyze_recording
from hoexp.sim.clock import FastClock, run_ticks
from hoexp.sim.closed_loop import remnant_gain
from hoexp.sim.platform import PlatformModel
from hoexp.sim.sources import ModelPilotSource
from hoexp.sim.tick import TrackingLoop


def _simulate(plan, condition, f_n, seed):
    loop = TrackingLoop(plan, condition)
    src = ModelPilotSource(plan, condition, k_n=remnant_gain(plan, condition, f_n), seed=seed)
    rec = {k: [] for k in ("u", "e", "x")}

    def sink(s):
        if s.in_window:
            for k in rec:
                rec[k].append(float(getattr(s, k)[0]))

    run_ticks(loop, src, PlatformModel(plan.platform, plan.timing.dt_s), FastClock(), sink)
    return (np.array(rec[k]) for k in ("u", "e", "x"))


@pytest.fixture(scope="module")
def c0_c3(paper_plan):
    return {c: identify(*_simulate(paper_plan, c, 0.1, seed=11), 100.0) for c in ("C0", "C3")}


def test_c0_run_has_no_output_response_from_c5(c0_c3):
    ident = c0_c3["C0"]
    assert ident.size == 43_680
    assert not ident.output_response(np.arange(5.0, 60.0, 0.5)).any()
    assert ident.critical_c < 5


def test_c3_run_has_output_response_at_c5(c0_c3):
    ident = c0_c3["C3"]
    m = ident.selected(5.0)
    assert m.has_output_response and m.VAF > 70
    assert ident.critical_c > 5


def test_truncated_recording_names_the_file(tmp_path, smoke_plan):
    headless_session("smoke", "1", str(tmp_path), log=lambda s: None)
    src = tmp_path / "smoke/1/C0/measurement-01.mcap"
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    with pytest.raises(RecordingError, match="cut.mcap"):
        analyze_recording(cut)


def test_analyze_full_smoke_session(tmp_path):
    headless_session("smoke", "2", str(tmp_path / "rec"), log=lambda s: None)
    out = tmp_path / "report"
    from hoexp.analysis import ArxGrid

    result = analyze_paths(
        [tmp_path / "rec"], out, grid=ArxGrid(n_a=range(1, 4), n_be=range(1, 4)), progress=False, log=None
    )
    assert len(result["runs"]) == 4 and len(result["groups"]) == 2 and not result["errors"]
    lines = (out / "runs.csv").read_text().splitlines()
    assert lines[0].startswith("subject,condition,run_id,rms_e_deg,quality,file,critical_c,c1_orders")
    assert len(lines) == 5
    for name in ("fig6a_output_response.png", "fig6b_vaf.png", "fig8b_critical_c.png", "fig7_bode_smoke_2_C3.png"):
        assert (out / name).stat().st_size > 10_000
    assert len(list((out / "runs").glob("*.json"))) == 4


def test_runs_of_two_plans_never_collapse_and_copies_are_named(tmp_path):
    """Issue 12: a smoke and a paper-plan-like run at the same subject/condition/run id both count;
    a second file of the same run is skipped with both files named."""
    import shutil

    import yaml
    from conftest import PLANS

    from hoexp.reports.report import measurement_runs

    other = yaml.safe_load((PLANS / "smoke.yaml").read_text())
    other["name"] = "smoke_b"
    plan_b = tmp_path / "smoke_b.yaml"
    plan_b.write_text(yaml.safe_dump(other))
    headless_session("smoke", "1", str(tmp_path / "rec"), log=lambda s: None)
    headless_session(str(plan_b), "1", str(tmp_path / "rec"), log=lambda s: None)
    files, skipped = measurement_runs([tmp_path / "rec"])
    assert len(files) == 8 and not [s for s in skipped if "measurement" in str(s[0])]
    copy = tmp_path / "copy" / "measurement-01.mcap"
    copy.parent.mkdir()
    shutil.copy(tmp_path / "rec/smoke/1/C3/measurement-01.mcap", copy)
    files, skipped = measurement_runs([tmp_path / "rec", tmp_path / "copy"])
    assert len(files) == 8
    (why,) = [reason for f, reason in skipped if f == copy]
    assert "the same run" in why and "rec/smoke/1/C3/measurement-01.mcap" in why
