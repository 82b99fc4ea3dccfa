"""The campaign command: spec checks, cache keys, the process pool against a Dask
LocalCluster, the cache on a second invocation, resuming, and the report."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from same_run import untimed

from sim.campaign import CampaignError, load_campaign, parse_campaign, run_campaign, tasks
from sim.cli import main
from sim.stats import analyse

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"

SMALL = f"""
name = "small"
analysis = "paper"
scenarios = ["{SCENARIOS / "paper_push.toml"}"]
wearers = [1, 12]          # the lightest and the heaviest wearer
controllers = ["zif", "bac", "cmc"]

[set]
duration = 5.5             # s: one scoring window from 4 s
"""


# The controller's timing diagnostics (s, or ms for the solve): what may differ.
TIMINGS = (
    "build_time",
    "feedback_time",
    "gait_time",
    "kinematics_time",
    "model_time",
    "solve_time_ms",
)


def _spec_file(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("change", "names"),
    [
        (('controllers = ["zif", "bac", "cmc"]', 'controllers = ["zif", "foo"]'), "controllers[1]"),
        (("wearers = [1, 12]", "wearers = []"), "wearers"),
        (('analysis = "paper"', 'analysis = "paper"\nbogus = 1'), "'bogus'"),
        (("wearers = [1, 12]", "wearers = [1, 13]"), "wearers[1]"),
        (("duration = 5.5", "duration = 5.5\ngait.bogus = 2"), "gait.bogus"),
        (("duration = 5.5", "duration = -1.0"), "duration"),
        (("paper_push.toml", "no_such.toml"), "scenarios[0]"),
        (("paper_push.toml", "paper\\npush.toml"), "scenarios[0]: expected a scenario file name"),
        (('analysis = "paper"', 'analysis = "paper"\nseeds = [0, -1]'), "seeds[1]: expected an"),
    ],
)
def test_a_bad_spec_exits_2_with_one_line_before_any_run(tmp_path, capsys, change, names):
    spec = _spec_file(tmp_path, SMALL.replace(*change))
    out = tmp_path / "out"
    assert main(["campaign", str(spec), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err, err
    assert err.startswith(f"coex-sim campaign: {spec}: ") and names in err, err
    assert not out.exists()  # nothing ran, nothing was written


def test_shipped_campaigns_are_the_studies_they_name():
    from sim.campaign.spec import threshold_searches

    paper = tasks(load_campaign(SCENARIOS / "campaign_paper.toml"))
    assert len(paper) == 12 * 3 * 2 and {t.scenario["duration"] for t in paper} == {20.0}
    assert {t.scenario["controller"]["model_wearer"] for t in paper} == {"nominal"}
    for name, model in (("exact", "simulated"), ("estimated", "estimated")):
        variant = tasks(load_campaign(SCENARIOS / f"campaign_paper_{name}.toml"))
        assert [t.labels for t in variant] == [t.labels for t in paper]
        assert {t.scenario["controller"]["model_wearer"] for t in variant} == {model}
    identified = tasks(load_campaign(SCENARIOS / "campaign_uncertainty_estimated.toml"))
    assert [t.labels for t in identified] == [
        t.labels for t in tasks(load_campaign(SCENARIOS / "campaign_uncertainty.toml"))
    ]
    assert {t.scenario["controller"]["model_wearer"] for t in identified} == {"estimated"}
    uncertainty = tasks(load_campaign(SCENARIOS / "campaign_uncertainty.toml"))
    assert len(uncertainty) == 8 * 3 * 3
    assert {t.scenario["wearer"] for t in uncertainty} == {"nominal"}
    assert {t.scenario["uncertainty"]["mass_scale"] for t in uncertainty} == {
        0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4
    }  # fmt: skip
    spec = load_campaign(SCENARIOS / "campaign_push_threshold.toml")
    assert len(threshold_searches(spec, tasks(spec))) == 3 * 12 * 4 * 3 * 2


def test_an_unknown_sweep_key_names_the_task(tmp_path):
    text = SMALL + '\n[[sweep]]\nkey = "gait.step_length"\nvalues = [0.1, 0.9]\n'
    with pytest.raises(CampaignError, match=r"gait.step_length = 0.9: .*gait.step_length"):
        load_campaign(_spec_file(tmp_path, text))


def test_tasks_are_the_product_and_keys_follow_configuration_and_code(tmp_path):
    text = SMALL + '\n[[sweep]]\nkey = "gait.clearance"\nvalues = [0.02, 0.03]\n'
    spec = load_campaign(_spec_file(tmp_path, text))
    all_tasks = tasks(spec, version="a")
    assert len(all_tasks) == 2 * 3 * 2  # sweep values x controllers x wearers
    assert len({t.key for t in all_tasks}) == len(all_tasks)
    first = all_tasks[0]
    assert first.labels == {
        "scenario": "paper_push",
        "wearer": 1,
        "controller": "zif",
        "seed": 0,
        "gait.clearance": 0.02,
    }
    assert first.scenario["gait"]["clearance"] == 0.02 and first.scenario["duration"] == 5.5
    assert [t.key for t in tasks(spec, version="a")] == [t.key for t in all_tasks]
    assert tasks(spec, version="b")[0].key != first.key  # another code version
    # the same run written differently (a default spelled out) has the same key
    same = parse_campaign(
        {
            "scenarios": [str(SCENARIOS / "paper_push.toml")],
            "wearers": [1],
            "controllers": ["zif"],
            "set": {"duration": 5.5, "gait": {"clearance": 0.02}, "world": {"timestep": 0.001}},
        },
        tmp_path,
    )
    assert tasks(same, version="a")[0].key == first.key


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small campaign through the process pool, then again (cached), then on a Dask
    LocalCluster into another folder."""
    from dask.distributed import LocalCluster

    root = tmp_path_factory.mktemp("campaign")
    spec = load_campaign(_spec_file(root, SMALL))
    pool = run_campaign(spec, root / "pool", workers=2, progress=False)
    again = run_campaign(spec, root / "pool", workers=2, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster:
        dask = run_campaign(
            spec, root / "dask", scheduler=cluster.scheduler_address, progress=False
        )
    return spec, root, pool, again, dask


def _metrics(folder: Path) -> dict[str, dict]:
    return {p.name: json.loads(p.read_text()) for p in (folder / "runs").glob("*.metrics.json")}


def test_pool_and_dask_give_identical_metrics(small):
    _, root, pool, _, dask = small
    assert len(pool.ran) == len(dask.ran) == 6 and not pool.failed and not dask.failed
    a, b = _metrics(root / "pool"), _metrics(root / "dask")
    assert sorted(a) == sorted(b) and len(a) == 6
    for name in a:  # everything but the timings of this machine
        for m in (a[name], b[name]):
            assert m["info"].pop("wall_time_s") > 0
            for timing in TIMINGS:
                assert m["diagnostics"].pop(timing)["mean"] > 0
        assert a[name] == b[name], name
    for name in a:  # the saved series too
        key = name.split(".")[0]
        x = np.load(root / "pool" / "runs" / f"{key}.trace.npz")
        y = np.load(root / "dask" / "runs" / f"{key}.trace.npz")
        assert all(np.array_equal(x[s], y[s], equal_nan=True) for s in x.files)


def test_a_second_invocation_runs_nothing(small):
    _, root, pool, again, _ = small
    assert again.ran == [] and sorted(again.cached) == sorted(pool.ran)
    index = json.loads((root / "pool" / "campaign.json").read_text())
    assert [i["ran"] for i in index["invocations"]] == [6, 0]
    assert index["state"] == "complete"


def test_an_interrupted_campaign_resumes_with_the_missing_run(small, tmp_path):
    spec, root, pool, _, _ = small
    folder = tmp_path / "resume"
    (folder / "runs").mkdir(parents=True)
    for p in (root / "pool" / "runs").iterdir():
        (folder / "runs" / p.name).write_bytes(p.read_bytes())
    lost = pool.ran[0]
    (folder / "runs" / f"{lost}.metrics.json").unlink()  # killed before its metrics
    resumed = run_campaign(spec, folder, workers=1, progress=False)
    assert resumed.ran == [lost] and len(resumed.cached) == 5


def _children(pid: int) -> set[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # the process ended meanwhile
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_campaign_leaves_no_worker_running(tmp_path):
    """SIGTERM to the campaign's process, while its two workers are in 60 s runs: the
    workers end with it instead of finishing their runs as orphans."""
    spec = _spec_file(
        tmp_path,
        SMALL.replace('"paper_push.toml', '"paper_free.toml')
        .replace('analysis = "paper"', 'analysis = "none"')
        .replace('["zif", "bac", "cmc"]', '["zif"]')
        .replace("duration = 5.5", "duration = 60.0"),
    )
    out = tmp_path / "out"
    code = f"from sim.cli import main; main(['campaign', {str(spec)!r}, '--out', {str(out)!r}, "
    code += "'--workers', '2', '--quiet'])"
    parent = subprocess.Popen([sys.executable, "-c", code], cwd=REPO)
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while len(workers) < 2 and time.monotonic() < deadline:  # the pool (and its tracker)
            time.sleep(0.5)
            workers = _children(parent.pid)
        assert len(workers) >= 2, "the campaign started no pool"
        time.sleep(2.0)  # the tasks are in the workers' queue by now
        workers = _children(parent.pid)
        assert json.loads((out / "campaign.json").read_text())["state"] == "running"
        parent.send_signal(signal.SIGTERM)
        parent.wait(timeout=30)
        deadline = time.monotonic() + 10
        while any(map(_alive, workers)) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(map(_alive, workers)), "workers still running after the campaign ended"
    finally:
        parent.kill()
        for pid in filter(_alive, workers):
            os.kill(pid, signal.SIGKILL)


def test_the_report_has_the_anova_table_and_the_plots(small, capsys):
    _, root, _, _, _ = small
    assert main(["report", str(root / "pool")]) == 0
    text = (root / "pool" / "report.md").read_text()
    assert "Repeated-measures ANOVA" in text and "| score | wearers | F | df | p |" in text
    assert "Bonferroni" in text and "**Verdict.**" in text
    for figure in ("scores_paper_push.png", "trace_paper_push.png"):
        path = root / "pool" / "figures" / figure
        assert f"(figures/{figure})" in text
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
    assert "local process pool of 2" in text  # the invocations, with their wall times


def test_the_reports_landing_table_holds_each_controllers_runs(small, capsys):
    """The landings table of the report: per controller its runs, the largest sole speeds
    and landing error over them and the x ZMP errors' median and count within 3 cm, as
    the runs' metrics give them."""
    _, root, _, _, _ = small
    assert main(["report", str(root / "pool")]) == 0
    text = (root / "pool" / "report.md").read_text()
    table = text.split("Landings (", 1)[1].split("\n\n", 2)[1].splitlines()[2:]
    rows = {line.split(" | ")[0][2:]: line.split(" | ") for line in table}
    metrics = list(_metrics(root / "pool").values())
    for c in ("zif", "bac", "cmc"):
        runs = [m for m in metrics if m["info"]["controller"] == c]
        row = rows[c.upper()]
        errors = np.array([m["zmp_settling"]["x_error_max"] for m in runs])
        assert row[1] == str(len(runs)) == "2"
        assert row[2] == f"{max(m['touchdowns']['speed_down']['max'] for m in runs):.3f}"
        assert row[3] == f"{max(m['touchdowns']['speed_along']['max'] for m in runs):.3f}"
        landing = max(m["diagnostics"]["landing_error"]["max"] for m in runs)
        assert row[4] == f"{1000 * landing:.1f}"
        assert row[5].startswith(f"{np.median(errors):.3f} (")
        assert row[6] == str(int(np.sum(errors <= 0.03)))


def test_report_of_a_folder_that_is_no_campaign_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no campaign.json" in capsys.readouterr().err


def _rows(scores: dict[str, list[float]]) -> list[dict]:
    """Metrics rows of one scenario: controller -> the x_ZMP score of wearers 1, 2, ..."""
    rows = []
    for controller, values in scores.items():
        for wearer, x in enumerate(values, start=1):
            rows.append(
                {
                    "task": {"scenario": "s", "wearer": wearer, "controller": controller},
                    "outcome": {"fell": False, "t_fall": None, "error": None},
                    "scores": {"zmp_x_p2p": x, "zmp_y_p2p": 0.1 + 0.01 * x, "pitch_rate_p2p": x},
                }
            )
    return rows


def test_repeated_measures_anova_matches_its_sums_of_squares():
    rng = np.random.default_rng(3)
    Y = rng.normal(0.4, 0.05, (12, 3)) + np.array([0.0, 0.03, 0.05])  # wearers x controllers
    (a,) = analyse(
        _rows({c: list(Y[:, k]) for k, c in enumerate(["zif", "bac", "cmc"])}),
        ["zif", "bac", "cmc"],
    )
    s = a.scores[0]
    n, k = Y.shape
    grand = Y.mean()
    ss_cond = n * np.sum((Y.mean(axis=0) - grand) ** 2)
    ss_subj = k * np.sum((Y.mean(axis=1) - grand) ** 2)
    ss_error = np.sum((Y - grand) ** 2) - ss_cond - ss_subj
    F = (ss_cond / (k - 1)) / (ss_error / ((k - 1) * (n - 1)))
    assert pytest.approx(F, rel=1e-10) == s.F
    assert (s.df_num, s.df_den) == (k - 1, (k - 1) * (n - 1))
    from scipy.stats import f as f_dist

    assert s.p == pytest.approx(f_dist.sf(F, k - 1, (k - 1) * (n - 1)), rel=1e-9)
    # Bonferroni over 3 pairs: the corrected p is 3 times the raw one, capped at 1
    for pr in s.pairs:
        assert pr.p_corrected == pytest.approx(min(1.0, 3 * pr.p))


def test_the_most_robust_controller_is_significantly_lowest_against_both():
    rng = np.random.default_rng(4)
    base = rng.normal(0.4, 0.05, 12)
    noise = lambda: rng.normal(0.0, 0.003, 12)  # noqa: E731
    clear = {"zif": base - 0.05 + noise(), "bac": base + noise(), "cmc": base + noise()}
    (a,) = analyse(_rows(clear), ["zif", "bac", "cmc"])
    assert a.scores[0].significant and a.scores[0].most_robust == "zif"
    assert "ZIF is significantly the most robust on x_ZMP p2p" in a.verdict()
    tied = {"zif": base - 0.05 + noise(), "bac": base - 0.05 + noise(), "cmc": base + noise()}
    (b,) = analyse(_rows(tied), ["zif", "bac", "cmc"])
    assert b.scores[0].significant and b.scores[0].most_robust is None


THRESHOLD = f"""
name = "threshold"
analysis = "push_threshold"
scenarios = ["{SCENARIOS / "paper_free.toml"}"]
wearers = [8]
controllers = ["zif"]

[threshold]
directions = ["+y"]
phases = ["late_single"]
pulses = [0.05]
step = 1
force_max = 4000.0
iterations = 3
after = 1.0
"""


@pytest.mark.parametrize(
    ("change", "names"),
    [
        (('directions = ["+y"]', 'directions = ["up"]'), "threshold.directions"),
        (("iterations = 3", "iterations = 0"), "threshold.iterations"),
        (("iterations = 3", "iterations = 3\nruns_per_force = 0"), "threshold.runs_per_force"),
        (("iterations = 3", "iterations = 3\njitter = -0.001"), "threshold.jitter"),
        (("step = 1", "step = 99"), "threshold.step"),
        (('analysis = "push_threshold"', 'analysis = "paper"'), "threshold"),
    ],
)
def test_a_bad_threshold_table_exits_2(tmp_path, capsys, change, names):
    spec = _spec_file(tmp_path, THRESHOLD.replace(*change))
    assert main(["campaign", str(spec), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and names in err, err
    assert not (tmp_path / "out").exists()


def test_push_threshold_bisects_the_force_and_resumes_from_the_cache(tmp_path):
    from coex_ctrl.gait import plan_footsteps
    from sim.campaign import load_results
    from sim.experiment import gait_parameters, simulate_scenario
    from sim.report import write_report
    from sim.scenario import load_scenario, parse_scenario
    from sim.threshold import results

    spec = load_campaign(_spec_file(tmp_path, THRESHOLD))
    first = run_campaign(spec, tmp_path / "out", workers=1, progress=False)
    assert len(first.ran) == 3 and not first.failed
    index, rows = load_results(tmp_path / "out")
    # the forces follow the bisection of [0, 4000] N on the outcomes
    lo, hi, survived = 0.0, 4000.0, []
    for m in rows:
        assert m["task"]["force"] == 0.5 * (lo + hi)
        ok = not m["outcome"]["fell"]
        survived.append(ok)
        lo, hi = (m["task"]["force"], hi) if ok else (lo, m["task"]["force"])
    # every run is the free walk with one pelvis push along +y in step 1's late single
    # support, simulated 1 s past the pulse
    plan = plan_footsteps(
        gait_parameters(load_scenario(SCENARIOS / "paper_free.toml")), (0, 0.088), (0, -0.088)
    )
    step = plan.steps[1]
    start = step.t_liftoff + 0.75 * (step.t_touchdown - step.t_liftoff)
    for task in first.tasks:
        (push,) = task.scenario["pushes"]
        assert push["force"] == [0.0, task.labels["force"], 0.0] and push["body"] == "pelvis"
        assert push["start"] == pytest.approx(start) and push["duration"] == 0.05
        assert task.scenario["duration"] == pytest.approx(start + 0.05 + 1.0)
        assert task.scenario["push_schedule"] == "none"
        assert task.fork == push["start"]  # one phase, one run per force: its pulse's start
    # the runs continue a checkpoint of the walk at the pulse: each is the run from the
    # stance (tests/test_checkpoint.py), here the last one against its campaign metrics
    _, straight, _ = simulate_scenario(parse_scenario(task.scenario, "run"))
    assert untimed(straight) == untimed({k: rows[-1][k] for k in straight})
    (found,) = results(spec.threshold, rows)
    assert found["impulse"] == pytest.approx(lo * 0.05)
    assert found["bounded"] == (not all(survived))
    mass = rows[0]["info"]["system_mass_kg"]
    omega = np.sqrt(9.81 / rows[0]["com_height_mean"])
    half_width = rows[0]["foot_half_size"][1]
    assert found["dcm_over_half_foot"] == pytest.approx(lo * 0.05 / (mass * omega) / half_width)
    # a second invocation replays the cache: nothing runs, the same searches come out
    again = run_campaign(spec, tmp_path / "out", workers=1, progress=False)
    assert again.ran == [] and sorted(again.cached) == sorted(first.ran)
    text = write_report(tmp_path / "out").read_text()
    assert "## Push thresholds" in text and "figures/thresholds_0_05s.png" in text
    assert (tmp_path / "out" / "figures" / "thresholds_0_05s.png").stat().st_size > 10_000


def test_a_force_counts_as_survived_only_when_every_perturbed_run_survives(tmp_path):
    """``runs_per_force = 3``: each force is tried by three runs whose pulses start 5 ms
    apart; one fall of the three makes the force a fall for the bisection."""
    from sim.campaign.cache import code_version
    from sim.campaign.run import _Bisection
    from sim.threshold import results

    text = THRESHOLD.replace("after = 1.0", "after = 1.0\nruns_per_force = 3\njitter = 0.005")
    spec = load_campaign(_spec_file(tmp_path, text.replace("iterations = 3", "iterations = 2")))
    plan = _Bisection(spec, tasks(spec, code_version()), code_version())
    assert plan.total == 2 * 3
    runs = tmp_path / "runs"
    runs.mkdir()
    rows = []

    def finish(batch, falls):
        for task, fell in zip(batch, falls, strict=True):
            metrics = {
                "outcome": {"fell": fell, "error": None},
                "info": {"system_mass_kg": 100.0},
                "com_height_mean": 9.81,
                "foot_half_size": [0.125, 0.05],
            }
            (runs / f"{task.key}.metrics.json").write_text(json.dumps(metrics))
            rows.append(metrics | {"task": task.labels})

    first = plan.round(runs, set())
    assert [t.labels["force"] for t in first] == [2000.0] * 3
    assert [t.labels["run"] for t in first] == [0, 1, 2]
    starts = [t.scenario["pushes"][0]["start"] for t in first]
    assert np.diff(starts) == pytest.approx([0.005, 0.005])
    finish(first, [False, True, False])  # the middle run falls: 2000 N is a fall
    second = plan.round(runs, set())[3:]
    assert [t.labels["force"] for t in second] == [1000.0] * 3
    finish(second, [False, False, False])
    assert plan.round(runs, set())[6:] == []  # two forces: done
    (found,) = results(spec.threshold, rows)
    assert found["force"] == 1000.0 and found["impulse"] == pytest.approx(50.0)
    assert found["bounded"]
