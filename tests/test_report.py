"""The report's tables and figures, from synthetic trial documents (no simulation)."""

import base64
import csv
import re

import numpy as np

from geodex_drake.experiments.report import (write_report, estimator_errors, plot_angles,
                                 representative_record, table_iii_rows, write_table)


def _document(angles=False):
    def record(feedback, trial, success, error):
        r = {"scenario": "wrench_grasp", "feedback": feedback, "trial": trial, "seed": trial,
             "success": success, "force_error_N": error, "object_rotation_deg": 0.5 + trial}
        if angles:
            times = np.linspace(0, 1, 11)
            r.update(angle_times_s=times.tolist(), angle_deg=(58 - 28 * times + trial).tolist(),
                     angle_reference_deg=(58 - 28 * times).tolist())
        return r

    estimated = [record("estimated", i, i != 3, 0.1 + 0.01 * i) for i in range(4)]
    raw = [record("raw", i, False, 1.0 + 0.1 * i) for i in range(4)]
    stats = {"n": 4, "ci_low": 0.3, "ci_high": 0.95,
             "force_error_N": {"success": {"n": 3, "mean": 0.11, "std": 0.01},
                               "failure": {"n": 1, "mean": 0.13, "std": None}}}
    return {"scenario": "wrench_grasp", "seed": 0, "overrides": {},
            "feedback": {"estimated": {**stats, "successes": 3, "success_rate": 0.75,
                                       "records": estimated},
                         "raw": {**stats, "successes": 0, "success_rate": 0.0,
                                 "ci_low": 0.0, "ci_high": 0.49, "records": raw,
                                 "force_error_N": {"success": {"n": 0, "mean": None,
                                                               "std": None},
                                                   "failure": {"n": 4, "mean": 1.15,
                                                               "std": 0.13}}}}}


def test_table_iii_rows_and_files(tmp_path):
    rows = table_iii_rows([_document()])
    assert [(r["feedback"], r["success rate"], r["95% CI"], r["paper (hardware)"])
            for r in rows] == [("estimated", "75%", "30-95%", "80%"), ("raw", "0%", "0-49%", "20%")]
    assert rows[0]["force error, successes [N]"] == "0.110 +- 0.010 (3)"
    assert rows[0]["force error, failures [N]"] == "0.130 (1)"  # one trial: no std
    assert rows[1]["force error, successes [N]"] == "n/a"  # none: missing, not 0 N
    assert rows[0]["rotation in the hand, median [deg]"] == "2.00"  # 0.5, 1.5, 2.5, 3.5
    md, path = write_table(rows, tmp_path, "table_iii")
    assert md.read_text().count("\n") == 4 and "| wrench_grasp | hardware | - | raw |" in md.read_text()
    with path.open() as stream:
        assert list(csv.DictReader(stream))[0]["successes"] == "3"


def test_representative_record_is_the_median_one():
    records = _document()["feedback"]["estimated"]["records"]
    assert representative_record(records)["trial"] == 1  # errors 0.10, 0.11, 0.12, 0.13
    assert representative_record([{"force_error_N": None}]) is None


def test_angle_figure(tmp_path):
    assert plot_angles(_document(angles=False), tmp_path / "none.png") is None
    path = plot_angles(_document(angles=True), tmp_path / "angles.png")
    assert path.stat().st_size > 10_000


def test_estimators_eq5_is_biased_and_normal_consistent_exact_without_noise():
    rows = estimator_errors(grasps=20, fingers=(3,), noise_levels=(0.0, 0.5))
    exact, noisy = rows
    assert float(exact["normal_consistent error [N]"]) < 1e-6
    assert float(exact["projection error [N]"]) > 0.05  # eq. 5's bias with exact readings
    assert float(noisy["normal_consistent error [N]"]) > float(exact["normal_consistent error [N]"])


def test_write_report_without_simulation(tmp_path):
    options = dict(traces=False, planning=False, estimators=False, progress=False)
    paths = write_report(_document(angles=True), tmp_path, **options)
    assert [p.name for p in paths] == ["trials_wrench_grasp.json", "table_iii.md",
                                       "table_iii.csv", "angles_wrench_grasp.png", "index.html"]
    assert all(p.stat().st_size > 0 for p in paths)
    # A second scenario's report into the same folder: one Table III with both.
    cylinder = _document()
    cylinder["scenario"] = "cylinder_grasp"
    write_report(cylinder, tmp_path, **options)
    table = (tmp_path / "table_iii.md").read_text()
    assert (table.index("| wrench_grasp | hardware | - | estimated")
            < table.index("| cylinder_grasp | hardware | - | raw"))
    assert "| 60% |" in table  # the paper's cylinder rate, next to ours
    # The same scenario at another sensor preset: its own file, its own rows.
    paper = _document()
    paper["overrides"] = {"sensor": "paper"}
    assert write_report(paper, tmp_path, **options)[0].name == "trials_wrench_grasp_paper.json"
    table = (tmp_path / "table_iii.md").read_text()
    assert (table.index("| wrench_grasp | hardware | - | raw")
            < table.index("| wrench_grasp | paper | - | estimated")
            < table.index("| cylinder_grasp | hardware | - |"))
    # The same scenario and preset with another setting: its own file and rows, the
    # setting shown; before, it took the paper run's file and its rows went.
    aware = _document()
    aware["overrides"] = {"sensor": "paper", "estimator": {"method": "saturation_aware"}}
    name = write_report(aware, tmp_path, **options)[0].name
    assert re.fullmatch(r"trials_wrench_grasp_paper_[0-9a-f]{8}\.json", name), name
    table = (tmp_path / "table_iii.md").read_text()
    assert table.count("| wrench_grasp | paper |") == 4
    assert '| wrench_grasp | paper | estimator.method="saturation_aware" | estimated' in table


def _images(page):
    """The PNGs of an index page, decoded from their data URIs."""
    return [base64.b64decode(data) for data in
            re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)]


def test_the_index_page_holds_the_tables_the_figures_and_the_commands(tmp_path):
    """index.html: Table III's rows, every PNG of the folder inline, the command of each
    trials document ("command not recorded" for an older one without it), and nothing
    fetched from elsewhere."""
    options = dict(traces=False, planning=False, estimators=False, progress=False)
    command = "geodex-drake trials wrench_grasp --n 4 --report 'my report' --set a=<b>"
    write_report({**_document(angles=True), "command": command}, tmp_path, **options)
    older = _document(angles=True)
    older["scenario"] = "cube_pivot"  # an older document: no "command"
    (tmp_path / "table_ii.csv").write_text("steps,SOCP [s]\n100,4.2\n")  # an earlier report's
    (tmp_path / "traces_cube_pivot_raw.png").write_bytes(b"\x89PNG\r\n\x1a\nnot a real one")
    paths = write_report(older, tmp_path, **options)
    assert paths[-1].name == "index.html"
    page = paths[-1].read_text()
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    for row in ("<td>wrench_grasp</td><td>hardware</td><td>-</td><td>estimated</td><td>4</td>",
                "<td>cube_pivot</td><td>hardware</td><td>-</td><td>raw</td><td>4</td>",
                "<td>75%</td><td>30-95%</td>", "<th>paper (hardware)</th>"):
        assert row in page, row
    assert "Table II" in page and "<td>100</td><td>4.2</td>" in page
    pngs = sorted(tmp_path.glob("*.png"))
    assert len(pngs) == 3  # angles of both, and the traces
    assert sorted(_images(page)) == sorted(p.read_bytes() for p in pngs)
    assert "traces_cube_pivot_raw.png: cube_pivot, raw feedback: force traces of the median " \
           "trial" in page
    assert ("<code>geodex-drake trials wrench_grasp --n 4 --report &#x27;my report&#x27; "
            "--set a=&lt;b&gt;</code>") in page  # escaped
    assert "cube_pivot (trials_cube_pivot.json, seed 0): <em>command not recorded</em>" in page
    assert not re.search(r"https?://", page) and "<script" not in page
    assert not re.search(r'(src|href)="(?!data:)', page)  # nothing but data URIs


def test_write_report_of_no_trials_writes_no_table(tmp_path):
    assert write_report(None, tmp_path, traces=False, planning=False, estimators=False,
                       progress=False) == []


def test_trials_report_command(tmp_path):
    """`geodex-drake trials ... --report DIR`, shortened: one 0.3 s trial scored from 0.1 s
    (seed 1: seed 0's perturbed grasp knocks the sphere away, and a trial without contact
    has no force error, so no representative trace)."""
    import subprocess
    import sys
    command = [sys.executable, "-m", "geodex_drake", "trials", "sphere_pinch", "--n", "1",
               "--seed", "1", "--feedback", "estimated", "--workers", "1", "--duration", "0.3",
               "--quiet",
               "--set", "metrics.convergence_time=0.1", "--set", "metrics.hold_start=0.1",
               "--set", "metrics.lift_end=0.3", "--report", str(tmp_path)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    names = {path.name for path in tmp_path.iterdir()}
    # The shortened run's settings (duration, metrics) are in its label: a hash suffix.
    (document,) = [n for n in names if n.startswith("trials_")]
    label = re.fullmatch(r"trials_(sphere_pinch_[0-9a-f]{8})\.json", document).group(1)
    assert {"table_iii.md", "table_iii.csv", f"traces_{label}_estimated.png", "table_ii.md",
            "table_ii.csv", "estimators.csv", "estimators.png", "index.html"} <= names
    assert "duration=0.3, metrics.convergence_time=0.1" in (tmp_path / "table_iii.csv").read_text()
    assert "| 100 |" in (tmp_path / "table_ii.md").read_text()
    page = (tmp_path / "index.html").read_text()
    assert "<h2>Table II" in page and "<td>sphere_pinch</td>" in page
    assert page.count('<img src="data:image/png;base64,') == len(list(tmp_path.glob("*.png")))
    assert "geodex-drake trials sphere_pinch --n 1 --seed 1" in page  # the command
    assert f"all of it in one page: {tmp_path / 'index.html'}" in result.stdout


def test_the_report_traces_the_median_trial_and_the_median_failure(tmp_path, monkeypatch):
    """Per feedback: the median trial's force traces, and the median failure's (which
    mechanism failed it); the estimate's one failure is trial 3, raw's median trial 1."""
    import geodex_drake.experiments.plotting
    import geodex_drake.experiments.report as report
    rerun = []
    monkeypatch.setattr(report, "rerun_trial",
                        lambda document, record: rerun.append(
                            (record["feedback"], record["trial"])) or record)

    def plot(result, path):
        path.write_text("png")
        return path

    monkeypatch.setattr(geodex_drake.experiments.plotting, "plot_force_traces", plot)
    written = write_report(_document(), tmp_path, planning=False, estimators=False,
                          progress=False)
    assert rerun == [("estimated", 1), ("estimated", 3), ("raw", 1)]  # raw's once
    assert {p.name for p in written} >= {
        "traces_wrench_grasp_estimated.png", "traces_wrench_grasp_estimated_failure.png",
        "traces_wrench_grasp_raw.png", "traces_wrench_grasp_raw_failure.png"}


def test_a_scenario_files_trials_are_reported_and_rerun_from_that_file(tmp_path):
    import pytest
    import yaml

    from geodex_drake.experiments.report import rerun_trial
    from geodex_drake.experiments.trials import file_sha256
    from geodex_drake.station.scenario import scenario_file

    path = tmp_path / "mine.yaml"
    entry = yaml.safe_load(scenario_file().read_text())["sphere_pinch"]
    path.write_text(yaml.safe_dump({"my_pinch": entry}))
    document = {**_document(), "scenario": "my_pinch", "seed": 1,
                "overrides": {"duration": 0.3}, "scenario_file": str(path),
                "scenario_file_sha256": file_sha256(path)}
    (row, _) = table_iii_rows([document])
    assert row["settings"] == f"scenario_file={path}, duration=0.3"
    result = rerun_trial(document, {"trial": 0, "feedback": "estimated"})
    assert result.scenario == "my_pinch" and result.times[-1] == pytest.approx(0.3)
    assert result.hand_fingers == ("thumb", "index", "middle", "ring")
    path.write_text(path.read_text().replace("mass: 0.082", "mass: 0.09"))
    with pytest.raises(ValueError, match="changed since its trials ran"):
        rerun_trial(document, {"trial": 0, "feedback": "estimated"})
