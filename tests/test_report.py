"""The report people read: the demo's page in real headless Chromium (no console error, every image
decodes), one colour per design, axes that show differences, confidence intervals, the design pictures,
gait, exploration, synergies and crawl animation, configurations and versions; the demo is bit-identical
run to run and shows its progress on a terminal."""
import html
import io
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console
from scipy import stats

from chelonia.present import plots, synergies
from chelonia.present.comparison import Comparison, Group, RunData, resolve
from chelonia.present.crawl import MAX_FRAMES, crawl_svg, frame_indices, limbs, simulate_crawl
from learning.sim.crawler import SIM_VERSION
from chelonia.cli.demo_study import run_demo
from chelonia.design import CrawlerDesign
from chelonia.store.ledger import Ledger
from chelonia.cli.progress import RunProgress
from chelonia.present.report import Files, design_pictures
from chelonia.present.synergies import synergies_of
from chelonia.model.morphology import morphology_of
from tests.browser import check_page
from tests.conftest import require_tool

SMALL = {"workers": 1, "sessions": 2, "iterations": 2, "rollouts": 6, "desert_sessions": 1}


def small_demo(home, console=None):
    watch = (lambda ids: RunProgress(home, ids, "demo", console=console)) if console is not None else None
    return run_demo(home, say=lambda m: None, watch=watch, **SMALL)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    home = tmp_path_factory.mktemp("demo")
    screen = io.StringIO()
    res = small_demo(home, Console(file=screen, force_terminal=True, width=120))
    return home, res, screen.getvalue()


def ledger_numbers(home):
    """Every reward of every rollout and evaluation, keyed by content (not by run id)."""
    db = sqlite3.connect(home / "chelonia.sqlite")
    rollouts = db.execute("SELECT r.tag, r.env, r.seed, o.k, o.n, o.attempt, o.reward, o.theta FROM rollouts o "
                          "JOIN runs r ON r.id = o.run ORDER BY 1, 2, 3, 4, 5, 6").fetchall()
    evals = db.execute("SELECT r.tag, r.env, r.seed, e.env, x.k, x.r, x.reward FROM eval_results x "
                       "JOIN evaluations e ON e.id = x.eval JOIN runs r ON r.id = e.run ORDER BY 1, 2, 3, 4, 5, 6"
                       ).fetchall()
    db.close()
    return rollouts, evals


def test_the_demo_is_bit_identical_run_to_run(demo, tmp_path):
    home, res, _ = demo
    again = small_demo(tmp_path / "again")
    first, second = ledger_numbers(home), ledger_numbers(tmp_path / "again")
    first_attempts = [r for r in first[0] if r[5] == 0]  # retries of invalid trials come on top
    assert len(first_attempts) == (4 * 2 + 2 * 1) * 2 * 7 and len(first[1]) == (4 * 2 + 2 * 1) * 2
    assert first == second
    assert res["summary"] == again["summary"]


def test_the_demo_shows_sessions_rollouts_and_time_left(demo):
    _, _, screen = demo
    assert "demo: rollouts" in screen and "sessions 10/10" in screen and "ETA" in screen
    assert "demo: transfer" in screen and "140/140" in screen


def test_the_demo_prints_the_fin_ranking_per_medium_and_the_transfer_matrix(demo):
    _, res, _ = demo
    text = res["summary"]
    assert "**Fins ranked on sim:poppy**" in text and "**Fins ranked on sim:desert**" in text
    ranked = res["outcomes"]["ranking"]
    assert len(ranked["sim:poppy"]) == 4 and len(ranked["sim:desert"]) == 2  # every fin in the lab, A and C outside
    assert [r["rank"] for r in ranked["sim:poppy"]] == [1, 2, 3, 4]
    means = [r["mean"] for r in ranked["sim:poppy"]]
    assert means == sorted(means, reverse=True)
    matrix = res["outcomes"]["transfer"]
    assert matrix["envs"] == ["sim:desert", "sim:poppy"] and "**Transfer matrix**" in text
    both = {r["design"] for r in matrix["rows"] if r["learned_on"] == "sim:desert"}
    assert len(both) == 2  # fins A and C were learned on both media: each has a full row
    for r in matrix["rows"]:
        assert set(r["cells"]) == {"sim:desert", "sim:poppy"} and all(c["n"] >= 1 for c in r["cells"].values())


def test_the_report_loads_in_headless_chromium_and_every_image_decodes(demo):
    chromium = require_tool("chromium")
    _, res, _ = demo
    result = check_page(chromium, Path(res["report"]))
    assert result.errors == []
    failed = [i for i in result.images if not i["ok"]]
    # plots: curves, last iteration, transfer, fins, gait, exploration, synergies; one body sheet (the four designs
    # share it), four fin sheets, four pictures of the folded robot (fold.png), four crawl animations
    assert failed == [] and len(result.images) == 7 + 1 + 4 + 4 + 4, result.images
    alts = " ".join(i["alt"] for i in result.images)
    assert sum(i["alt"].startswith("fold of ") for i in result.images) == 4, alts
    for wanted in ("learning_curves", "last_iteration", "transfer", "body sheet", "fin sheet", "gait", "exploration",
                   "synergies", " in sim:poppy, run "):
        assert wanted in alts, wanted


def test_the_page_names_every_run_its_configuration_and_the_software(demo):
    home, res, _ = demo
    page = open(res["report"]).read()
    for rid in res["runs"]:
        assert rid in page
    shown = html.unescape(page)
    assert '"mode": "consistent"' in shown and "numpy" in page and "matplotlib" in page  # the defaults, once
    assert shown.count('"mode": "consistent"') == 1 and ">defaults</td>" in page  # each run: its changes
    assert page.count("<animate ") == 0  # the animations are images (data URIs), the page has no markup of its own
    assert "http://" not in page.split("<body>")[1].replace("http://www.w3.org", "")
    assert page.count(f"re-simulated with simulator model {SIM_VERSION}, the model the run was recorded with") == 4


def test_a_crawl_re_run_by_another_model_than_the_runs_says_so():
    from chelonia.present.report import crawl_note

    assert crawl_note(SIM_VERSION, "sim:poppy").endswith("the model the run was recorded with")
    note = crawl_note("1", "sim:desert")
    assert f"today's simulator model {SIM_VERSION}" in note and "recorded with model 1" in note
    assert "not one of its recorded trials" in note


def _figures(monkeypatch):
    figs = []
    monkeypatch.setattr(plots, "png_bytes", lambda fig: figs.append(fig) or b"")
    return figs


def _demo_figures(demo, monkeypatch):
    """The demo's comparison and the figures its curves, transfer, gait and exploration plots draw."""
    home, res, _ = demo
    with Ledger(home) as ledger:
        c = resolve(ledger, list(res["tags"].values()))
    figs = _figures(monkeypatch)
    for plot in (plots.plot_curves, plots.plot_transfer, plots.plot_gait, plots.plot_exploration):
        plot(c)
    return c, figs


def test_one_colour_per_design_in_every_plot(demo, monkeypatch):
    c, figs = _demo_figures(demo, monkeypatch)
    colour = {plots.name_of(d): plots.colours(c)[t] for t, d in c.designs.items()}
    checked = 0
    for fig in figs:
        for ax in fig.axes:
            for line in ax.get_lines():
                name = next((n for n in colour if line.get_label().startswith(n)), None)
                if name is not None:
                    assert line.get_color() == colour[name], (line.get_label(), line.get_color())
                    checked += 1
    assert checked >= 4 * 3 and len(set(colour.values())) == 4


def synthetic(last_values):
    """A comparison of one design with one group whose sessions end at `last_values`."""
    runs = [RunData({"id": f"r{i}", "seed": i, "status": "finished"}, [v - 1.0, v], [np.zeros((4, 10))] * 2, [{}, {}],
                    np.full((2, 4), 0.1)) for i, v in enumerate(last_values)]
    d = CrawlerDesign()
    return Comparison({d.tag: d}, [Group(d.tag, "sim:poppy", "groups", {}, 2, 20, None, runs)], [])


def test_the_last_iteration_axis_spans_the_data_not_zero(monkeypatch):
    figs = _figures(monkeypatch)
    plots.plot_last(synthetic([26.0, 26.8, 27.5, 28.0]))
    lo, hi = figs[0].axes[0].get_xlim()
    assert 24 < lo < 26 and 28 < hi < 30


def test_confidence_interval_is_students_t():
    m = np.array([[26.0, 1.0], [27.0, np.nan], [28.5, 3.0], [27.2, np.nan]])
    mean, half, n = plots.mean_ci(m)
    lo, hi = stats.t.interval(0.95, 3, loc=m[:, 0].mean(), scale=stats.sem(m[:, 0]))
    assert mean[0] == pytest.approx(m[:, 0].mean()) and half[0] == pytest.approx((hi - lo) / 2)
    assert n.tolist() == [4, 2] and mean[1] == 2.0
    assert np.isnan(plots.mean_ci(np.array([[5.0]]))[1][0])  # one session: no interval, not zero


def test_limbs_are_rigid_and_mirror_images():
    m = morphology_of(CrawlerDesign())
    rng = np.random.default_rng(1)
    lo, hi = np.array(m.limits_rad).T
    q = rng.uniform(lo, hi, size=(30, 4))
    q[:, 1], q[:, 3] = q[:, 0], q[:, 2]  # the same angles on both sides
    (arm_l, fin_l), (arm_r, fin_r) = limbs(m, q)
    arm_mm = np.linalg.norm(np.asarray(m.fin_joint_mm)) / 10
    assert np.allclose(np.linalg.norm(arm_l[:, 1] - arm_l[:, 0], axis=1), arm_mm)
    assert np.allclose(fin_l * [1, -1, 1], fin_r) and np.allclose(arm_l * [1, -1, 1], arm_r)
    # the fin is a rigid plate: distances between its outline points do not change with the angles
    d0 = np.linalg.norm(fin_l[0, 0] - fin_l[0, 7])
    assert np.allclose(np.linalg.norm(fin_l[:, 0] - fin_l[:, 7], axis=1), d0)


def test_the_crawl_animation_follows_the_simulated_body_path():
    d = CrawlerDesign()
    m = morphology_of(d)
    crawl = simulate_crawl(m, "sim:poppy", plots.policy_of(d), np.full((4, 10), 0.05), "test")
    assert crawl.path.shape[1] == 3 and np.allclose(crawl.path[0], 0) and len(crawl.q) == len(crawl.path)
    assert crawl.reward_cm == pytest.approx(crawl.path[-1, 0] - crawl.path[0, 0])
    svg = crawl_svg(m, crawl, "test")
    frames = re.findall(r'values="([^"]+)"', svg)
    shown = min(len(crawl.path), MAX_FRAMES)
    assert len(frames) == 6 and all(f.count(";") == shown - 1 for f in frames)
    kept = frame_indices(1000)  # a long rollout: at most MAX_FRAMES frames, evenly, the first and last among them
    assert len(kept) == MAX_FRAMES and kept[0] == 0 and kept[-1] == 999 and np.all(np.diff(kept) > 0)
    # where it starts (a circle at the first pose), where it ends (a square at the last), its heading at both
    x0, y0 = crawl.path[0, :2]
    x1, y1 = crawl.path[-1, :2]
    assert f'<circle cx="{x0:.2f}" cy="{-y0:.2f}"' in svg and f'<rect x="{x1 - 0.6:.2f}" y="{-y1 - 0.6:.2f}"' in svg
    assert svg.count('marker-end="url(#head)"') == 2 and ">start<" in svg and ">end<" in svg


def test_synergies_from_the_posterior_or_an_explicit_form_and_none_otherwise():
    W = np.arange(12.0).reshape(4, 3)
    posterior = {"Omega": {"shape": [4, 3], "data": W.ravel().tolist()},
                 "tau_shape": {"shape": [2], "data": [4.0, 6.0]}, "tau_rate": {"shape": [2], "data": [2.0, 2.0]},
                 "alpha_shape": {"shape": [2, 3], "data": [1.0] * 6}, "alpha_rate": {"shape": [2, 3], "data": [0.5] * 6}}
    s = synergies_of(posterior)
    assert np.array_equal(s.W, W) and s.tau.tolist() == [2.0, 3.0] and np.all(s.alpha == 2.0)
    explicit = synergies_of({"W": W.tolist(), "tau": [1.0, 2.0], "alpha": [[1.0, 2.0, 3.0]] * 2})
    assert np.array_equal(explicit.W, W) and explicit.alpha.shape == (2, 3)
    assert synergies_of({"mean": {"shape": [4, 10], "data": [0.0] * 40}}) is None and synergies_of(None) is None


def test_log_axis_ticks_of_the_synergy_plot_are_plain_numbers(monkeypatch):
    """The report draws text without mathtext, so tick labels must not be TeX (`$\\mathdefault{10^{4}}$`)."""
    W = np.arange(12.0).reshape(4, 3)
    states = [{"W": W.tolist(), "tau": [1e4 * (k + 1), 30.0], "alpha": [[0.5, 2e3, 8e5]] * 2} for k in range(3)]
    run = RunData({"id": "r0", "seed": 0, "status": "finished"}, [1.0, 2.0, 3.0], [np.zeros((4, 10))] * 3, states,
                  np.full((3, 4), 0.1))
    d = CrawlerDesign(label="fin $x$")
    c = Comparison({d.tag: d}, [Group(d.tag, "sim:poppy", "groups", {}, 3, 20, None, [run])], [])
    figs = []
    monkeypatch.setattr(synergies, "png_bytes", lambda fig: figs.append(fig) or b"")
    with plots.text_as_written():
        synergies.plot_synergies(c)
        figs[0].canvas.draw()
    log_axes = [ax for ax in figs[0].axes if ax.get_yscale() == "log"]
    assert len(log_axes) == 2
    for ax in log_axes:
        shown = [t.get_text() for minor in (False, True) for t in ax.get_yticklabels(minor=minor) if t.get_text()]
        assert shown and all(float(t.replace("\u2212", "-")) > 0 for t in shown), shown
    legend = [t.get_text() for t in log_axes[0].get_legend().get_texts()]
    assert any(t.startswith("fin $x$") for t in legend), legend


def test_a_render_png_in_the_design_folder_is_shown(demo, tmp_path):
    home, res, _ = demo
    tag = res["tags"]["natator"]
    with Ledger(home) as ledger:
        folder = Path(ledger.design(tag).folder)
        c = resolve(ledger, [tag])

    def alts(out):
        return [p.alt for d in design_pictures(c, Files(out)) for p in d["pictures"]]

    assert not any("fold-render" in a for a in alts(tmp_path / "a"))
    (folder / "fold-render.png").write_bytes(plots.plot_fins(synthetic([1.0])))
    assert f"fold-render of {tag}" in alts(tmp_path / "b") and (tmp_path / "b" / "designs" / f"{tag}-fold-render.png").is_file()
    (folder / "fold-render.png").unlink()


def test_the_page_is_small_labelled_and_fits_a_1280_px_window(demo):
    chromium = require_tool("chromium")
    _, res, _ = demo
    index = Path(res["report"])
    folder = sum(p.stat().st_size for p in index.parent.rglob("*") if p.is_file())
    assert index.stat().st_size < 60_000 and folder < 2_500_000, (index.stat().st_size, folder)
    page = index.read_text()
    for raw in ("last_ci95", "last_mean", "transfer_sim:", "_n<", "area_cm2", "2x7"):
        assert raw not in page, raw
    for label in ("last iteration (cm), mean ± 95% CI", "executed on sim:desert (cm)", "area (cm²)",
                  "configuration vs the defaults", "iterations done"):
        assert label in page, label
    budgets = set(re.findall(r"<td>(\d+ × \d+ rollouts)</td>", page))
    assert budgets == {"2 × 7 rollouts"}  # one way of writing a budget, in every table
    from PIL import Image as PILImage

    shot = check_page(chromium, index, screenshot=True, width=1280)
    assert shot.errors == [] and PILImage.open(io.BytesIO(shot.screenshot)).width <= 1280  # nothing wider


def test_every_group_has_its_own_colour_line_style_and_marker(demo):
    home, res, _ = demo
    with Ledger(home) as ledger:
        c = resolve(ledger, list(res["tags"].values()))
    col, sty = plots.colours(c), plots.styles(c)
    looks = [(col[g.tag], *sty[i]) for i, g in enumerate(c.groups)]
    assert len(c.groups) == 6 and len(set(looks)) == len(looks)
    a = [i for i, g in enumerate(c.groups) if g.tag == res["tags"]["caretta"]]
    assert len(a) == 2 and sty[a[0]][0] != sty[a[1]][0]  # one fin in two media: two line styles
    assert len({plots.env_styles(c)[g.env] for g in c.groups}) == 2


def test_fewer_than_four_sessions_are_thin_lines_and_four_a_band(monkeypatch):
    from matplotlib.collections import PolyCollection

    figs = _figures(monkeypatch)
    plots.plot_curves(synthetic([26.0, 27.0]))
    plots.plot_curves(synthetic([26.0, 26.8, 27.5, 28.0]))
    few, many = (f.axes[0] for f in figs)
    assert not any(isinstance(p, PolyCollection) for p in few.collections) and len(few.get_lines()) == 1 + 2
    assert sum(isinstance(p, PolyCollection) for p in many.collections) == 1 and len(many.get_lines()) == 1


def test_legends_sit_outside_the_panels(demo, monkeypatch):
    _, figs = _demo_figures(demo, monkeypatch)
    for fig in figs:
        assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert len(labels) == len(set(labels)) >= 6, labels


def test_the_synergy_plot_reads_the_sampling_distribution_not_the_posterior():
    """In release mode the sampler draws with 1.5 W and tau / 1.5 (learning.groups): the plot shows those."""
    W = np.arange(12.0).reshape(4, 3)
    state = {"Omega": {"shape": [4, 3], "data": W.ravel().tolist()},
             "tau_shape": {"shape": [2], "data": [4.0, 6.0]}, "tau_rate": {"shape": [2], "data": [2.0, 2.0]},
             "alpha_shape": {"shape": [2, 3], "data": [1.0] * 6}, "alpha_rate": {"shape": [2, 3], "data": [0.5] * 6},
             "summary": {"W": (1.5 * W).tolist(), "tau": [2.0 / 1.5, 3.0 / 1.5], "alpha": [[2.0] * 3] * 2}}
    sampled = synergies.sampling_of(state)
    assert np.allclose(sampled.W, 1.5 * W) and np.allclose(sampled.tau, [2.0 / 1.5, 2.0])
    no_summary = {k: v for k, v in state.items() if k != "summary"}
    assert np.allclose(synergies.sampling_of(no_summary).W, W)  # an older state: its posterior, as sampled


def test_a_release_mode_learner_state_is_drawn_as_sampled(tmp_path):
    from learning.algos import make_algorithm

    d = CrawlerDesign()
    policy = plots.policy_of(d)
    rng = np.random.default_rng(0)
    algo = make_algorithm("groups", policy, rng, {"mode": "release", "rollouts": 6})
    theta = algo.ask(rng)
    algo.tell(theta, rng.normal(size=len(theta)), np.ones(len(theta), dtype=bool))
    state = algo.state()
    W, std = algo.sampling()
    assert np.allclose(synergies.sampling_of(state).W, W) and np.allclose(W, 1.5 * algo.post.Omega)
