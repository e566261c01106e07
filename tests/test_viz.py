"""Figures, viewer page, report page and the plot/view/report commands (headless, Agg)."""

from __future__ import annotations

import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from matplotlib.figure import Figure
from synthetic import trot_plan
from typer.testing import CliRunner

from ciplan.viz import figures
from ciplan.viz.figures import FIGURES, write_figures
from ciplan.viz.report import report_html, stages_table, write_report
from ciplan.viz.viewer import VIEWER_DIV_ID, viewer_figure, write_viewer_html

EXPECTED_AXES = {"gait": 1, "complementarity": 4, "forces": 4, "base": 3, "foot_heights": 1,
                 "top_view": 1}
MIN_PIXEL_VARIANCE = 50.0  # grey levels²; an empty white canvas has 0


def pixel_variance(figure: Figure) -> float:
    figure.canvas.draw()
    rgba = np.asarray(figure.canvas.buffer_rgba(), dtype=float)
    grey = rgba[..., :3].mean(axis=-1)
    return float(grey.var())


@pytest.fixture(scope="module")
def trot():
    return trot_plan()


@pytest.fixture(scope="module")
def trot_without_discovery():
    return trot_plan(discovery=False)


@pytest.fixture(scope="module")
def standing():
    from ciplan.testing import standing_plan

    return standing_plan(horizon=0.5, dt=0.05)


@pytest.fixture(scope="module")
def plan_file(trot, tmp_path_factory):
    return trot.save(tmp_path_factory.mktemp("plan") / "trot.npz")


def test_blank_canvas_has_no_variance():
    figure = figures._figure(4, 3)
    assert pixel_variance(figure) == 0.0


def test_every_figure_is_registered():
    assert set(FIGURES) == set(EXPECTED_AXES)


@pytest.mark.parametrize("name", list(EXPECTED_AXES))
def test_figure_drawn_with_expected_axes(name, trot):
    figure = FIGURES[name](trot)
    assert isinstance(figure, Figure)
    assert len(figure.axes) == EXPECTED_AXES[name]
    assert pixel_variance(figure) > MIN_PIXEL_VARIANCE
    for axes in figure.axes:
        assert axes.has_data() or axes.patches or axes.collections
        assert axes.get_xlabel() or axes.get_shared_x_axes().get_siblings(axes) != [axes]
        assert axes.get_ylabel(), f"{name}: an axis has no y label"


@pytest.mark.parametrize("name", list(EXPECTED_AXES))
def test_figure_of_standing_plan(name, standing):
    """No swing, zero complementarity products everywhere: figures still draw."""
    figure = FIGURES[name](standing)
    assert pixel_variance(figure) > MIN_PIXEL_VARIANCE


def test_axes_have_units(trot):
    units = re.compile(r"\[[^\]]+\]")
    for name, draw in FIGURES.items():
        figure = draw(trot)
        for axes in figure.axes:
            if axes.get_xlabel():
                assert units.search(axes.get_xlabel()), (name, axes.get_xlabel())
            assert units.search(axes.get_ylabel()) or name == "gait", (name, axes.get_ylabel())


def test_gait_figure_names_feet_and_bars_match_contact(trot):
    figure = figures.gait_figure(trot)
    axes = figure.axes[0]
    ticks = {round(tick): label.get_text()
             for tick, label in zip(axes.get_yticks(), axes.get_yticklabels())}
    assert ticks == {3: "LH", 2: "RH", 1: "LF", 0: "RF"}  # LH on top
    bars = axes.collections  # one BrokenBarHCollection per foot
    assert len(bars) == 4
    stance_time = [sum(path.get_extents().width for path in bar.get_paths()) for bar in bars]
    expected = [(trot.contact[:, i] >= 0.5) @ trot.dt for i in range(4)]
    assert np.allclose(stance_time, expected)


def test_complementarity_rows_and_floor(trot, trot_without_discovery):
    both = figures.complementarity_figure(trot)
    assert len(both.axes) == 4
    assert all(axes.get_yscale() == "log" for axes in both.axes)
    titles = " ".join(axes.get_title() for axes in both.axes)
    assert "discovery" in titles and "refined" in titles
    assert "drawn at" in both.axes[0].get_ylabel()
    # the refined synthetic trot satisfies complementarity: every line sits on the floor
    for axes in both.axes[2:]:
        for line in axes.get_lines():
            assert np.allclose(line.get_ydata(), figures.LOG_FLOOR)
    # the relaxed discovery solution does not
    assert max(line.get_ydata().max() for line in both.axes[0].get_lines()) > 1e-3

    refined_only = figures.complementarity_figure(trot_without_discovery)
    assert len(refined_only.axes) == 2
    assert "no discovery" in refined_only._suptitle.get_text()


def test_forces_figure_shows_friction_margin(trot):
    figure = figures.forces_figure(trot)
    labels = [line.get_label() for line in figure.axes[0].get_lines()]
    assert any("μ f_N" in label for label in labels)
    assert [axes.get_ylabel().split()[0] for axes in figure.axes] == ["LH", "RH", "LF", "RF"]


def test_top_view_has_goal_box_and_footholds(trot):
    axes = figures.top_view_figure(trot).axes[0]
    labels = [h.get_label() for h in axes.get_legend().legend_handles]
    assert any(label.startswith("goal box") for label in labels)
    assert any(label.startswith("goal yaw") for label in labels)
    assert sum(label.endswith("footholds") for label in labels) == 4
    assert axes.get_aspect() == 1.0


def test_write_figures_png_and_svg(trot, tmp_path):
    out = tmp_path / "figs"
    paths = write_figures(trot, out)
    assert len(paths) == 2 * len(FIGURES)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths)  # no temp files
    for path in paths:
        data = path.read_bytes()
        if path.suffix == ".png":
            assert data.startswith(b"\x89PNG")
        else:
            assert ET.fromstring(data).tag.endswith("svg")


# --- viewer -----------------------------------------------------------------------------------


def test_viewer_figure_frames_and_controls(trot):
    figure = viewer_figure(trot)
    assert len(figure.frames) == len(trot.t)
    layout = figure.layout
    labels = [button.label for button in layout.updatemenus[0].buttons]
    assert any("Play" in label for label in labels) and any("Pause" in label for label in labels)
    assert len(layout.sliders[0].steps) == len(trot.t)
    # every frame updates the same dynamic traces (the robot drawings: test_viewer_meshes.py)
    assert len({len(frame.data) for frame in figure.frames}) == 1
    assert figure.frames[0].traces == figure.frames[-1].traces


def test_viewer_force_lines_are_scaled(trot):
    figure = viewer_figure(trot, force_scale=0.002)
    forces = figure.frames[10].data[-1]
    z = np.array([v for v in forces.z if v is not None]).reshape(4, 2)
    assert np.allclose(z[:, 1] - z[:, 0], 0.002 * trot.foot_force[10, :, 2])


def test_viewer_subsamples_long_plans(trot):
    figure = viewer_figure(trot, max_frames=20)
    assert len(figure.frames) <= 20
    assert figure.frames[-1].name == f"f{len(trot.t) - 1}"


def test_viewer_html_is_self_contained(trot, tmp_path):
    path = write_viewer_html(trot, tmp_path / "plan.html")
    text = path.read_text()
    assert f'id="{VIEWER_DIV_ID}"' in text
    assert "Plotly.newPlot" in text or "Plotly.react" in text
    assert not re.search(r"<script[^>]+src=", text), "the page must not load scripts"
    assert not re.search(r"<link[^>]+href=", text)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.html"]


# --- report -----------------------------------------------------------------------------------


def test_report_contents(trot, tmp_path):
    path = write_report(trot, tmp_path / "report.html")
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>")
    for name in FIGURES:
        assert f'id="figure-{name}"' in text
    assert text.count('src="data:image/svg+xml;base64,') == len(FIGURES)
    assert f'id="{VIEWER_DIV_ID}"' in text
    assert "refinement" in text and "143" in text  # stage table
    assert "contact_gap" in text  # verifier checks
    assert not re.search(r"<script[^>]+src=", text)
    markup = re.sub(r"<script[^>]*>.*?</script>", "", text, flags=re.S)  # plotly.js aside
    assert not re.search(r'(src|href)="https?://', markup)


def test_stages_table_tolerates_missing_and_extra_keys():
    html = stages_table([{"status": "ok"}, {"name": "refine", "iterations": 3, "mu": 0.1},
                         "not a dict"])
    assert "stage 1" in html and "refine" in html and "—" in html
    assert "<th>mu</th>" in html
    assert "no stage statistics" in stages_table([])


def test_report_survives_a_plan_the_verifier_rejects(standing):
    import dataclasses

    broken = dataclasses.replace(standing, robot={"name": "mystery"})
    text = report_html(broken)
    assert "verifier could not run" in text
    assert "figure-gait" in text and VIEWER_DIV_ID in text


# --- command line -----------------------------------------------------------------------------


def test_cli_plot_view_report(plan_file, tmp_path):
    from ciplan.cli import app

    runner = CliRunner()
    result = runner.invoke(app, ["plot", str(plan_file), "--out", str(tmp_path / "figs")])
    assert result.exit_code == 0, result.output
    assert len(list((tmp_path / "figs").glob("*.png"))) == len(FIGURES)
    assert len(list((tmp_path / "figs").glob("*.svg"))) == len(FIGURES)

    result = runner.invoke(app, ["view", str(plan_file), "--out", str(tmp_path / "plan.html")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "plan.html").stat().st_size > 100_000

    result = runner.invoke(app, ["report", str(plan_file), "--out", str(tmp_path / "r.html")])
    assert result.exit_code == 0, result.output
    assert "figure-gait" in (tmp_path / "r.html").read_text()


def test_cli_plot_only_png(plan_file, tmp_path):
    from ciplan.cli import app

    result = CliRunner().invoke(app, ["plot", str(plan_file), "--out", str(tmp_path),
                                      "--format", "png"])
    assert result.exit_code == 0, result.output
    assert {p.suffix for p in tmp_path.iterdir()} == {".png"}


@pytest.mark.parametrize("args, message", [
    (["view", "{missing}", "--out", "{tmp}/a.html"], "not found"),
    (["report", "{bad}", "--out", "{tmp}/a.html"], "not a readable plan file"),
    (["view", "{plan}", "--out", "{tmp}/a.png"], "expected a file name ending in .html"),
    (["plot", "{plan}", "--out", "{tmp}/figs", "--format", "gif"], "--format gif"),
])
def test_cli_errors_are_one_line_with_exit_code_2(args, message, plan_file, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    values = {"missing": tmp_path / "missing.npz", "bad": bad, "plan": plan_file,
              "tmp": tmp_path}
    argv = [arg.format(**values) for arg in args]
    result = subprocess.run([sys.executable, "-m", "ciplan.cli", *argv], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "a.html").exists()


def test_viewer_draws_the_terrain_finely():
    """On terrain the ground surface is sampled every 2 cm and follows the terrain's heights
    (a standing plan at the origin, in front of the stairs)."""
    pytest.importorskip("plotly")
    from ciplan.terrain import builtin_terrain
    from ciplan.testing import standing_plan
    from ciplan.viz.viewer import viewer_figure

    plan = standing_plan()
    plan.terrain = builtin_terrain("stairs").describe()
    plan.goal = dict(plan.goal, x=2.0)
    figure = viewer_figure(plan)
    ground = next(trace for trace in figure.data if trace.name == "ground")
    x, z = np.asarray(ground.x), np.asarray(ground.z)
    assert x.shape[1] > 50
    np.testing.assert_allclose(z, builtin_terrain("stairs").height(x, np.asarray(ground.y)))
    assert z.max() == pytest.approx(0.4)
