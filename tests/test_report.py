"""Evaluation statistics (envs/report.py) on hand-made trial rows: bootstrap intervals
against cases whose resampling distribution is known exactly, the paper's Table 3 beside
every object row. No JAX, no MJX: fast."""

import numpy as np
import pytest

from envs import report


def test_scene_bootstrap_matches_the_exact_resampling_distribution():
    # 20 scenes of one attempt, 10 successes: a resample's rate is Binomial(20, 0.5) / 20,
    # whose 2.5% and 97.5% quantiles are 6/20 and 14/20 (CDF 0.021 at 5, 0.058 at 6; 0.942 at
    # 13, 0.979 at 14).
    succ, trials = np.r_[np.ones(10), np.zeros(10)], np.ones(20)
    lo, hi = report.scene_bootstrap_interval((succ, trials), resamples=20000)
    assert (lo, hi) == pytest.approx((0.30, 0.70))
    # Two scenes, 1/1 and 0/1: resamples give 1, 0.5, 0 with probabilities 1/4, 1/2, 1/4.
    assert report.scene_bootstrap_interval((np.array([1.0, 0.0]), np.ones(2))) == pytest.approx([0.0, 1.0])
    # Nothing to resample.
    assert report.scene_bootstrap_interval((np.array([2.0]), np.array([3.0]))) == pytest.approx([2 / 3, 2 / 3])


def test_paired_bootstrap_of_a_difference():
    # Method a succeeds in all 10 scenes, b fails in one: a resample's difference is
    # Binomial(10, 0.1) / 10: 2.5% quantile 0, 97.5% quantile 0.3 (CDF 0.930 at 2, 0.987 at 3).
    ones = np.ones(10)
    b = ones.copy()
    b[3] = 0
    lo, hi = report.scene_bootstrap_interval((ones, ones, b, ones), resamples=20000)
    assert (lo, hi) == pytest.approx((0.0, 0.3))
    # Identical methods: no difference in any resample.
    assert report.scene_bootstrap_interval((b, ones, b, ones)) == pytest.approx([0.0, 0.0])


def rows_for(method, per_scene, objects=("apple", "banana"), experiment="exp2"):
    """Trial rows: per_scene[s] = list of successes of the scene's attempts."""
    rows = []
    for s, outcomes in enumerate(per_scene):
        for t, ok in enumerate(outcomes):
            rows.append(
                dict(experiment=experiment, method=method, scene=s, attempt=t, object=objects[t % len(objects)],
                     success=bool(ok), reason="ok" if ok else "blocked", blocked_by="none" if ok else "other_object",
                     counted=True, placement_ok=True, scene_objects=len(outcomes), scene_removed=int(sum(outcomes)),
                     pads_free=bool(ok or t % 2))
            )
    return rows


def test_clustered_interval_is_wider_than_wilson_for_all_or_nothing_scenes():
    # 40 scenes of 5 attempts, each scene all successes or all failures: 200 attempts but
    # only 40 independent outcomes.
    rows = rows_for("idt", [[s % 2] * 5 for s in range(40)])
    e = report.summarize(rows, "paper", ("apple", "banana"))["experiments"]["exp2"]["idt"]
    wilson = e["ci95"][1] - e["ci95"][0]
    scenes = e["ci95_scenes"][1] - e["ci95_scenes"][0]
    assert e["success_rate"] == pytest.approx(0.5)
    assert scenes > 1.8 * wilson, (scenes, wilson)


def test_summary_macro_rate_pairs_and_pad_checks():
    # idt: apple always, banana never; maf: the same scenes, apple only in even scenes.
    idt = rows_for("idt", [[1, 0, 1] for _ in range(6)])
    maf = rows_for("maf", [[s % 2 == 0, 0, s % 2 == 0] for s in range(6)])
    summary = report.summarize(idt + maf, "paper", ("apple", "banana"))
    e = summary["experiments"]["exp2"]["idt"]
    assert e["per_object"]["apple"]["success_rate"] == 1.0 and e["per_object"]["banana"]["success_rate"] == 0.0
    assert e["success_rate"] == pytest.approx(12 / 18)
    assert e["macro_success_rate"] == pytest.approx(0.5)  # (1 + 0) / 2, not 12 / 18
    pair = summary["paired"]["exp2"]["idt-maf"]
    assert pair["difference"] == pytest.approx(12 / 18 - 6 / 18) and pair["scenes"] == 6
    assert pair["ci95"][0] <= pair["difference"] <= pair["ci95"][1]
    # Pad check: failures at attempt 1 had pads_free True (t odd) and no palm check (rows
    # of runs before it): the obstacle arrived.
    assert e["pads_checked"] == 18
    assert e["blocked_pads_free"] == {"obstacle_there": 0, "palm_obstacle_there": 0, "obstacle_arrived": 6}
    assert summary["experiments"]["exp2"]["maf"]["blocked_pads_free"]["obstacle_there"] == 6
    # The same failures with the palm on something at the commanded pose in even scenes.
    for r in idt:
        if r["pads_free"] and not r["success"]:
            r["palm_free"] = r["scene"] % 2 == 1
    split = report.summarize(idt + maf, "paper", ("apple", "banana"))["experiments"]["exp2"]["idt"]["blocked_pads_free"]
    assert split == {"obstacle_there": 0, "palm_obstacle_there": 3, "obstacle_arrived": 3}


def test_solver_limit_counts_only_rows_that_measured_it():
    rows = rows_for("idt", [[1, 0, 1] for _ in range(2)])
    assert "solver_limit" not in report.summarize(rows, "paper", ("apple", "banana"))["experiments"]["exp2"]["idt"]
    for i, r in enumerate(rows):  # 6 attempts: steps at the limit 0, 3, 0, 3, ...; the last one unmeasured
        r["solver_limit_steps"] = None if i == 5 else 3 * (i % 2)
    e = report.summarize(rows, "paper", ("apple", "banana"))["experiments"]["exp2"]["idt"]["solver_limit"]
    at_limit = [r for r in rows[:5] if r["solver_limit_steps"]]
    assert e["attempts_measured"] == 5 and e["attempts_at_limit"] == len(at_limit) == 2 and e["steps_at_limit"] == 6
    assert e["success_rate_at_limit"] == pytest.approx(np.mean([r["success"] for r in at_limit]))


def test_overflow_counts_only_rows_that_measured_it_and_apart_from_the_solver_limit():
    rows = rows_for("idt", [[1, 0, 1] for _ in range(2)])
    assert "overflow" not in report.summarize(rows, "paper", ("apple", "banana"))["experiments"]["exp2"]["idt"]
    for i, r in enumerate(rows):  # 6 attempts, all measured: steps dropped 0, 0, 5, 0, 0, 1; none at the limit
        r["overflow_steps"], r["solver_limit_steps"] = (5 if i == 2 else 1 if i == 5 else 0), 0
    e = report.summarize(rows, "paper", ("apple", "banana"))["experiments"]["exp2"]["idt"]
    hit = [rows[2], rows[5]]
    assert e["overflow"]["attempts_measured"] == 6 and e["overflow"]["attempts_overflowed"] == 2
    assert e["overflow"]["steps_overflowed"] == 6
    assert e["overflow"]["success_rate_overflowed"] == pytest.approx(np.mean([r["success"] for r in hit]))
    assert e["solver_limit"]["attempts_at_limit"] == 0 and e["solver_limit"]["success_rate_at_limit"] is None


def test_clearing_rates_and_their_scene_intervals():
    # Clutter removal, 20 scenes of 5 objects: 10 cleared in 5 straight successes, 10 stopped
    # after 2 failures with nothing removed. Cleared 50 of 100; attempts per cleared object
    # (50 + 20) / 50. A resample holding k cleared scenes (k ~ Binomial(20, 0.5), 2.5% and
    # 97.5% quantiles 6 and 14) clears k / 20 and needs (5k + 2(20 - k)) / 5k attempts each;
    # 2,000 resamples place a percentile within one step of k (5-6, 14-15).
    rows = []
    for s in range(20):
        outcomes = [1] * 5 if s % 2 else [0, 0]
        for t, ok in enumerate(outcomes):
            rows.append(dict(experiment="exp2", method="idt", scene=s, attempt=t, object="apple", success=bool(ok),
                             reason="ok" if ok else "missed", blocked_by="none", counted=True, placement_ok=True,
                             scene_objects=5, scene_removed=int(sum(outcomes))))
    summary = report.summarize(rows, "clear", ("apple",))
    e = summary["experiments"]["exp2"]["idt"]
    assert e["percent_cleared"] == pytest.approx(50.0)
    lo, hi = e["percent_cleared_ci95"]
    assert 25.0 - 1e-9 <= lo <= 30.0 + 1e-9 and 70.0 - 1e-9 <= hi <= 75.0 + 1e-9, (lo, hi)
    assert e["attempts_per_cleared"] == pytest.approx(1.4)
    per = lambda k: (5 * k + 2 * (20 - k)) / (5 * k)
    lo_a, hi_a = e["attempts_per_cleared_ci95"]
    assert per(15) - 1e-9 <= lo_a <= per(14) + 1e-9 and per(6) - 1e-9 <= hi_a <= per(5) + 1e-9, (lo_a, hi_a)
    md = report.markdown(summary, "clear")
    assert f"| percent cleared [95%] | 50.0 [{lo:.1f}, {hi:.1f}] |" in md
    assert f"| attempts per cleared object [95%] | 1.40 [{lo_a:.2f}, {hi_a:.2f}] |" in md
    # Nothing removed: no rate of attempts per cleared object.
    stuck = [dict(r, success=False, reason="missed", scene_removed=0) for r in rows if r["scene"] == 0]
    e = report.summarize(stuck, "clear", ("apple",))["experiments"]["exp2"]["idt"]
    assert e["percent_cleared"] == 0.0 and e["attempts_per_cleared"] is None and e["attempts_per_cleared_ci95"] is None


def test_markdown_quotes_the_paper_per_object():
    rows = rows_for("idt", [[1, 1]] * 3, objects=("brown_brick", "clamp"), experiment="exp1")
    rows += rows_for("pca", [[1, 0]] * 3, objects=("brown_brick", "clamp"), experiment="exp1")
    md = report.markdown(report.summarize(rows, "paper", ("brown_brick", "clamp")))
    brick = next(line for line in md.splitlines() if line.startswith("| brown_brick"))
    clamp = next(line for line in md.splitlines() if line.startswith("| clamp"))
    assert brick.rstrip().endswith("| 100 / 70 |") and clamp.rstrip().endswith("| 100 / 30 |")
    assert "**95 / 69**" in md  # exp1 totals, methods in the table's order
    assert "idt-pca" in md and "range" not in md
    assert set(report.PAPER_TABLE3) == set(__import__("envs.objects", fromlist=["OBJECTS"]).OBJECTS)


def test_paper_exp1_totals_are_the_mean_of_its_ten_objects():
    from envs import objects

    for m, total in report.PAPER_TOTALS["exp1"].items():
        assert np.mean([report.PAPER_TABLE3[o][m] for o in objects.OBJECT_SETS["exp1"]]) == total


def test_wilson_interval_holds_its_rate_and_ends_exactly_at_0_and_1():
    for n in range(1, 301):
        for k in range(n + 1):
            lo, hi = report.wilson_interval(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0, (k, n, lo, hi)
        assert report.wilson_interval(0, n)[0] == 0.0 and report.wilson_interval(n, n)[1] == 1.0
    # The formula's own floats: 10 of 10 computes to 0.9999999999999999 at the top.
    assert report.wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=5e-4)


def test_success_plot_draws_a_method_that_never_failed_and_one_that_never_succeeded(tmp_path):
    # 10 of 10 and 0 of 69: counts whose interval ends the formula puts a rounding error off.
    rows = rows_for("idt", [[1]] * 10) + rows_for("pca", [[0]] * 69)
    summary = report.summarize(rows, "paper", ("apple", "banana"))
    path = tmp_path / "success.png"
    report.success_plot(summary, str(path))
    assert path.stat().st_size > 1000


def test_a_method_without_counted_attempts_reports_no_figures_not_zeros():
    """pca attempted nothing that counted (e.g. every scene's placement failed for it): its
    mean, its scene interval and its paired difference are missing, shown "-", never 0."""
    rows = rows_for("idt", [[1, 0]] * 3) + [dict(r, counted=False) for r in rows_for("pca", [[0, 0]] * 3)]
    summary = report.summarize(rows, "paper", ("apple", "banana"))
    pca = summary["experiments"]["exp2"]["pca"]
    assert pca["trials"] == 0 and pca["macro_success_rate"] is None and pca["ci95_scenes"] is None
    pair = summary["paired"]["exp2"]["idt-pca"]
    assert pair == {"difference": None, "ci95": None, "scenes": 0}
    md = report.markdown(summary)
    assert "| macro (mean of objects) | 50.0 | - |" in md
    assert "| scene-clustered 95% | [50.0, 50.0] | - |" in md
    assert "| idt-pca | - | - | 0 |" in md
