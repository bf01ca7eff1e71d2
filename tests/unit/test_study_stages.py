"""``hoexp study``'s resumption rule (hoexp.study.stages) and the report template on a small study folder."""

from __future__ import annotations

import json
import os
from html import unescape

from hoexp.study.stages import STAGE_FILE, clear_stage, recordings_fingerprint, valid_record, write_record


def test_a_finished_stage_is_valid_until_an_input_or_output_changes(tmp_path):
    folder = tmp_path / "fit"
    folder.mkdir()
    (folder / "fits.csv").write_text("a,b\n1,2\n")
    (folder / "sub").mkdir()
    (folder / "sub" / "x.json").write_text("{}")
    key = dict(hoexp="0", recordings=dict(sha256="abc", files=3), grid=None)
    assert valid_record(folder, key) is None  # not finished yet
    rec = write_record(folder, "fit", key, 1.5, dict(fits=1))
    assert set(rec["outputs"]) == {"fits.csv", "sub/x.json"}
    assert valid_record(folder, key)["info"] == dict(fits=1)
    assert valid_record(folder, dict(key, grid={"n_a": [1]})) is None  # other settings
    (folder / "fits.csv").write_text("a,b\n1,3\n")
    assert valid_record(folder, key) is None  # an output changed
    write_record(folder, "fit", key, 1.5)
    (folder / "sub" / "x.json").unlink()
    assert valid_record(folder, key) is None  # an output is missing
    clear_stage(folder)
    assert not folder.exists()  # a finished earlier call's folder is removed before the stage runs again
    partial = tmp_path / "mc"
    partial.mkdir()
    (partial / "r1.json").write_text("{}")
    clear_stage(partial)
    assert (partial / "r1.json").is_file()  # an interrupted call's outputs stay (a study resumes from them)
    assert STAGE_FILE == "stage.json"


def test_the_recordings_fingerprint_sees_added_and_touched_files(tmp_path):
    (tmp_path / "1" / "C0").mkdir(parents=True)
    run = tmp_path / "1" / "C0" / "measurement-01.mcap"
    run.write_bytes(b"x" * 10)
    first = recordings_fingerprint(tmp_path)
    assert first["files"] == 1 and recordings_fingerprint(tmp_path) == first
    os.utime(run, ns=(1, 1))
    assert recordings_fingerprint(tmp_path) != first
    (tmp_path / "1" / "C0" / "measurement-02.mcap").write_bytes(b"y")
    assert recordings_fingerprint(tmp_path)["files"] == 2


def test_the_report_renders_a_folder_with_only_the_statistics(tmp_path):
    from hoexp.reports.stats_report import write_stats
    from hoexp.study.html import write_report
    from hoexp.study.run import StudyOptions

    analysis = tmp_path / "analysis"
    analysis.mkdir()
    groups = [
        dict(plan_name="p", subject=str(s), condition=c, critical_c=float(3 + s + 4 * k + (s * k) % 3))
        for s in range(1, 7)
        for k, c in enumerate(["C0", "C1", "C2"])
    ]
    write_stats(analysis, groups)
    with open(analysis / "conditions.csv", "w") as fh:
        fh.write("subject,condition,n_runs,rms_e_deg,critical_c\n")
        for g in groups:
            fh.write(f"{g['subject']},{g['condition']},5,1.0,{g['critical_c']}\n")
    summary = dict(plan=dict(name="p", path="p.yaml", sha256="0" * 64), recordings="rec", out=str(tmp_path), stages={})
    html = write_report(tmp_path, summary, StudyOptions()).read_text(encoding="utf-8")
    sentence = json.loads((analysis / "stats.json").read_text())["analyses"][0]["sentence"]
    assert sentence in unescape(html)
    for tid in ("critical-c", "anova-0", "posthoc-0", "runs-per-cell", "stages"):
        assert f'<table id="{tid}"' in html, tid
    assert 'href="analysis/stats.json"' in html and 'href="analysis/conditions.csv"' in html
    assert "The fit stage was not run" in html and "No Monte Carlo study in this report" in html
    assert "http://" not in html and "https://" not in html
