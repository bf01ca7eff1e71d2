"""``hoexp study`` end to end: five subjects of the paper plan flown by the simulated pilot with a
subject spread, one command to report.html, a second call that reuses every stage, and the report
rendered in headless Chromium (Debian's ``chromium``) with every figure and table on the page."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from hoexp.cli import main
from tests.conftest import PLANS

pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]  # five whole sessions first: ~9 min on a busy 2-core machine

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FIGURES = ("fig6a", "fig6b", "fig8b", "fig10", "fig9")
TABLES = (
    "critical-c",
    "anova-0",
    "posthoc-0",
    "runs",
    "table4",
    "fits",
    "table5",
    "recommended",
    "runs-per-cell",
    "stages",
)


@pytest.fixture(scope="module")
def paper_spread(tmp_path_factory):
    """Five subjects' whole sessions of the paper plan with a subject spread, two at a time (`hoexp session`)."""
    root = tmp_path_factory.mktemp("study")
    data = yaml.safe_load((PLANS / "roggenkamper2016_yaw.yaml").read_text(encoding="utf-8"))
    data["name"] = "paper_spread"
    data["simulated_pilot"]["subject_spread"] = 0.15
    plan = root / "paper_spread.yaml"
    plan.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    rec = root / "rec"
    subjects = list(data["design"]["subjects"])
    env = dict(os.environ, MPLBACKEND="Agg")
    for pair in (subjects[i : i + 2] for i in range(0, len(subjects), 2)):
        procs = [
            subprocess.Popen(
                [sys.executable, "-m", "hoexp", "session", str(plan), "--subject", s, "--pilot", "model"]
                + ["--clock", "fast", "--recordings", str(rec), "--no-announce"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                env=env,
            )
            for s in pair
        ]
        for p in procs:
            _, err = p.communicate(timeout=600)
            assert p.returncode == 0, err[-2000:]
    return root, plan, rec


@pytest.fixture(scope="module")
def study(paper_spread):
    root, plan, rec = paper_spread
    out = root / "out"
    argv = ["study", str(plan), "--recordings", str(rec), "--out", str(out), "--realizations", "20"]
    argv += ["--fn", "0.1,0.2", "--workers", "2", "--no-progress"]
    return root, out, argv


def test_one_command_gives_the_results_section(study, capsys):
    root, out, argv = study
    assert main(argv) == 0
    text = capsys.readouterr().out
    for stage in ("analyze", "fit", "montecarlo"):
        assert re.search(rf"\[\d/3\] {stage}\s+.*about .* left\)", text), (stage, text)
        assert re.search(rf"\[\d/3\] {stage}\s+done in", text), (stage, text)
    (out / "first-call.txt").write_text(text, encoding="utf-8")  # the stage times, for a reader of the test's folder
    stats = json.loads((out / "analysis" / "stats.json").read_text(encoding="utf-8"))
    (anova,) = stats["analyses"]
    assert anova["status"] == "ok" and anova["n_subjects"] == 5 and anova["k"] == 5
    assert anova["sentence"].startswith("F(") and "ε = " in anova["sentence"]
    assert anova["sentence"] in text
    assert (out / "fit" / "fitted_plan.yaml").is_file() and (out / "fit" / "table4.csv").is_file()
    for name in ("fig9.png", "r2.csv", "recommended_c.json"):
        assert (out / "montecarlo" / name).is_file(), name
    summary = json.loads((out / "study.json").read_text(encoding="utf-8"))
    assert [summary["stages"][s]["status"] for s in ("analyze", "fit", "montecarlo")] == ["computed"] * 3
    assert (out / "report.html").stat().st_size > 100_000


def test_a_second_call_reuses_every_stage(study, capsys):
    root, out, argv = study
    if not (out / "study.json").is_file():
        assert main(argv) == 0
    before = {
        s: (out / d / "stage.json").read_text() for s, d in (("a", "analysis"), ("f", "fit"), ("m", "montecarlo"))
    }
    capsys.readouterr()
    assert main(argv) == 0
    text = capsys.readouterr().out
    for stage in ("analyze", "fit", "montecarlo"):
        assert re.search(rf"\[\d/3\] {stage}\s+reused \(finished", text), (stage, text)
    summary = json.loads((out / "study.json").read_text(encoding="utf-8"))
    assert [summary["stages"][s]["status"] for s in ("analyze", "fit", "montecarlo")] == ["reused"] * 3
    after = {s: (out / d / "stage.json").read_text() for s, d in (("a", "analysis"), ("f", "fit"), ("m", "montecarlo"))}
    assert after == before
    (out / "second-call.txt").write_text(text, encoding="utf-8")


def test_usage_errors(tmp_path, capsys):
    assert main(["study", "smoke", "--recordings", str(tmp_path), "--out", str(tmp_path / "o"), "--skip", "plot"]) == 2
    assert "plot" in capsys.readouterr().err
    assert main(["study", "smoke", "--recordings", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 4
    assert "no such folder" in capsys.readouterr().err
    assert main(["study", "smoke", "--recordings", str(tmp_path), "--out", str(tmp_path / "o")]) == 4
    assert "no recordings" in capsys.readouterr().err


def _chromium(*args, cwd: Path, timeout=120) -> subprocess.CompletedProcess:
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={cwd / 'chromium-profile'}",
    ]
    return subprocess.run([CHROMIUM, *flags, *args], capture_output=True, text=True, timeout=timeout, cwd=cwd)


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt-get install -y chromium)")
def test_the_report_renders_offline_in_chromium(study, tmp_path):
    root, out, argv = study
    if not (out / "report.html").is_file():
        assert main(argv) == 0
    html = (out / "report.html").read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html), "the report must load nothing from outside"
    # a copy that says, once loaded, how many images decoded (the report itself stays as written)
    probe = out / "probe.html"
    probe.write_text(
        html.replace(
            "</body>",
            "<script>window.addEventListener('load', function () { document.body.setAttribute('data-decoded', "
            "Array.prototype.filter.call(document.images, function (i) { return i.naturalWidth > 0; }).length); });"
            "</script></body>",
        ),
        encoding="utf-8",
    )
    dom = _chromium("--virtual-time-budget=10000", "--dump-dom", probe.as_uri(), cwd=tmp_path).stdout
    n_images = len(re.findall(r"<img ", dom))
    assert re.search(rf'data-decoded="{n_images}"', dom), dom[:500]
    for fid in FIGURES:
        m = re.search(rf'<figure id="{fid}">\s*<img src="data:image/png;base64,([^"]+)"', dom)
        assert m, fid
        assert base64.b64decode(m.group(1))[:8] == b"\x89PNG\r\n\x1a\n"
    assert re.search(r'<figure id="fig7-', dom)
    for tid in TABLES:
        m = re.search(rf'<table id="{tid}"[^>]*>(.*?)</table>', dom, re.S)
        assert m and "<td>" in m.group(1), tid
    assert "Greenhouse" in dom and 'id="anova-sentence"' in dom and "Recommended c = " in dom
    assert "sha256" in dom and "runs per subject and condition" in dom.lower()
    shot = tmp_path / "report.png"
    res = _chromium(
        "--window-size=1280,2600",
        "--hide-scrollbars",
        f"--screenshot={shot}",
        (out / "report.html").as_uri(),
        cwd=tmp_path,
    )
    assert shot.is_file() and shot.stat().st_size > 50_000, res.stderr[-2000:]
    if os.environ.get("HOEXP_SCREENSHOT_DIR"):  # docs/images/study_report.png is made this way
        shutil.copy(shot, Path(os.environ["HOEXP_SCREENSHOT_DIR"]) / "study_report.png")


def test_a_changed_output_is_recomputed_and_a_skip_is_honoured(study, capsys):
    root, out, argv = study
    if not (out / "study.json").is_file():
        assert main(argv) == 0
    table = out / "analysis" / "conditions.csv"
    table.write_text(table.read_text() + "\n", encoding="utf-8")  # no longer what the stage wrote
    capsys.readouterr()
    assert main([*argv, "--skip", "montecarlo"]) == 0
    text = capsys.readouterr().out
    assert re.search(r"\[1/3\] analyze\s+done in", text) and re.search(r"\[2/3\] fit\s+reused", text)
    assert re.search(r"\[3/3\] montecarlo\s+skipped \(--skip\)", text)
