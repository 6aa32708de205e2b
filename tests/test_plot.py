"""Figures: the sun path's legend and hour marks, nothing clipped or overlapping, the loss
history's start and validation markers, the comparison figure's metric names, caption and SH
ringing note, and the render times in the metrics table."""

import datetime as dt
import zoneinfo

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from probeopt.design import preset
from probeopt.lighting import SunPathPrior
from probeopt.plot import (
    comparison_figure,
    hour_marks,
    partition_figure,
    plot_loss_history,
    sun_path_label,
)
from probeopt.plot._history import LABEL_GAP
from probeopt.render._comparison import format_seconds

TOL_PLOT = {
    # An hour mark is the sample nearest the whole hour: within half the 5-minute step.
    "hour_mark_minutes": 2.5,
    # Text extents are in display pixels; a pixel of slack for antialiasing.
    "bbox_px": 1.0,
}


@pytest.fixture(scope="module")
def berlin():
    return SunPathPrior(52.52, 13.405, dates="2026-06-21", hours=(14.0, 18.0), tz="Europe/Berlin")


def _times(prior):
    return np.asarray(prior.times_ns).astype("datetime64[ns]")


def test_sun_path_label_days_hours_zone(berlin):
    label = sun_path_label(_times(berlin), "Europe/Berlin")
    assert label == "sun path 2026-06-21, 14:00–18:00 Europe/Berlin (UTC+02:00)"
    # The same instants in UTC: two hours earlier on the clock.
    assert sun_path_label(_times(berlin)) == "sun path 2026-06-21, 12:00–16:00 UTC"
    days = SunPathPrior(
        52.52, 13.405, date_range=("2026-06-01", "2026-06-03"), hours=(14, 18), tz="Europe/Berlin"
    )
    assert sun_path_label(_times(days), "Europe/Berlin").startswith(
        "sun path 2026-06-01 – 2026-06-03 (3 days), 14:00–18:00"
    )
    listed = SunPathPrior(0.0, 0.0, dates=["2026-03-20", "2026-06-21"], hours=(9, 12))
    assert sun_path_label(_times(listed)).startswith("sun path 2026-03-20, 2026-06-21, 09:00")


def test_hour_marks_are_whole_local_hours(berlin):
    times = _times(berlin)
    marks = hour_marks(times, "Europe/Berlin")
    assert [hour for _, hour in marks] == [14, 15, 16, 17, 18]
    zone = zoneinfo.ZoneInfo("Europe/Berlin")
    for index, hour in marks:
        seconds = int(times[index].astype("datetime64[s]").astype(np.int64))
        local = dt.datetime.fromtimestamp(seconds, dt.UTC).astimezone(zone)
        whole = local.replace(hour=hour % 24, minute=0, second=0)
        assert abs((local - whole).total_seconds()) / 60 <= TOL_PLOT["hour_mark_minutes"]


def _texts(fig):
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    drawn = list(fig.texts)
    # Inset axes (a colour bar's, a map's) are children of an axes, not in fig.axes.
    for ax in [*fig.axes, *(child for a in fig.axes for child in a.child_axes)]:
        drawn += [*ax.texts, ax.title]
        if ax.get_legend() is not None:
            drawn += ax.get_legend().get_texts()
        if ax.axison:  # a 3D view with its axes off keeps tick labels it never draws
            for axis in (ax.xaxis, ax.yaxis):
                drawn += [axis.label, *axis.get_ticklabels()]
    out = [
        (t.get_text(), _extent(t, renderer))
        for t in drawn
        if t.get_visible() and t.get_text().strip()
    ]
    return out, fig.bbox


def _extent(text, renderer):
    """The text's box in display pixels; a 3D text's box around its projected anchor (matplotlib
    projects it only while drawing, so its own extent afterwards is not where it was drawn)."""
    from matplotlib.transforms import Bbox
    from mpl_toolkits.mplot3d import art3d, proj3d

    box = text.get_window_extent(renderer)
    if not isinstance(text, art3d.Text3D):
        return box
    x, y, _ = proj3d.proj_transform(*text.get_position_3d(), text.axes.get_proj())
    cx, cy = text.axes.transData.transform((x, y))
    return Bbox.from_bounds(cx - box.width / 2, cy - box.height / 2, box.width, box.height)


def _inside(box, frame):
    slack = TOL_PLOT["bbox_px"]
    return (
        box.x0 >= frame.x0 - slack
        and box.y0 >= frame.y0 - slack
        and box.x1 <= frame.x1 + slack
        and box.y1 <= frame.y1 + slack
    )


def test_partition_figure_legend_marks_and_nothing_clipped(berlin):
    fig = partition_figure(
        preset("14d"),
        sun_path=berlin.directions,
        sun_times=_times(berlin),
        tz="Europe/Berlin",
    )
    map_ax, sphere_ax = fig.axes[0], fig.axes[1]
    legend = [t.get_text() for t in map_ax.get_legend().get_texts()]
    assert legend[0] == "sun path 2026-06-21, 14:00–18:00 Europe/Berlin (UTC+02:00)"
    marks = [t.get_text() for t in map_ax.texts if t.get_text().endswith(" h")]
    assert marks == ["14 h", "15 h", "16 h", "17 h", "18 h"]
    texts, frame = _texts(fig)
    for text, box in texts:
        assert _inside(box, frame), text  # the 3D view's labels and the titles are not clipped
    # The zenith label of the 3D view and its title do not overlap, nor does either touch the
    # map's title.
    boxes = {t: b for t, b in texts}
    zenith = boxes["zenith"]
    for title in (sphere_ax.get_title(), map_ax.get_title()):
        assert not zenith.overlaps(boxes[title]), title
    assert not boxes[sphere_ax.get_title()].overlaps(boxes[map_ax.get_title()])


def test_partition_figure_without_times_still_labels_the_path(berlin):
    fig = partition_figure(preset("14d"), sun_path=berlin.directions)
    assert "sun path" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    fig = partition_figure(preset("14d"))  # no sun-path prior
    assert all("sun" not in t.get_text() for t in fig.axes[0].get_legend().get_texts())


def test_loss_history_names_the_start_and_marks_validation():
    history = np.linspace(0.05, 0.01, 30)
    starts = [
        {"name": "14d-indoor", "train_loss": 0.0105, "val_loss": 0.012},
        {"name": "14d", "train_loss": 0.012, "val_loss": 0.0135},
        {"name": "random-0", "train_loss": 0.02, "val_loss": None},  # failed the checks
    ]
    ax = plot_loss_history(
        history, name="optimized-k14-from-14d-indoor", start="14d-indoor", starts=starts
    )
    assert "optimized-k14-from-14d-indoor" in ax.get_title()
    assert "winning start: 14d-indoor" in ax.get_title()
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[0] == "training loss (start 14d-indoor)"
    assert "validation loss of each start's final design" in legend[1]
    assert "not per step" in legend[1]
    names = [t.get_text() for t in ax.texts]
    assert names == ["14d-indoor (winner)", "14d"]
    # The markers sit at the last step at the recorded validation losses (the proxy is empty).
    points = np.concatenate([c.get_offsets() for c in ax.collections if len(c.get_offsets())])
    np.testing.assert_array_equal(points, [[29, 0.012], [29, 0.0135]])
    # Close validation losses get labels apart (they printed on top of each other).
    close = [{"name": n, "val_loss": v} for n, v in [("a", 0.0120), ("b", 0.01201), ("c", 0.02)]]
    ax = plot_loss_history(history, start="a", starts=close)
    low, high = (np.log10(v) for v in ax.get_ylim())
    heights = sorted(np.log10(t.xyann[1]) for t in ax.texts)
    assert min(np.diff(heights)) >= LABEL_GAP * (high - low) * (1 - 1e-9), heights
    # Without starts it is the plain curve.
    plain = plot_loss_history(history)
    assert [t.get_text() for t in plain.get_legend().get_texts()] == ["training loss"]


def test_comparison_figure_names_metrics_and_shows_ringing():
    rng = np.random.default_rng(0)
    render = rng.integers(0, 255, (16, 16, 3), dtype=np.uint8)
    env = np.full((8, 16, 3), 128, np.uint8)
    negative = np.zeros((8, 16), bool)
    negative[:4] = True  # half the map
    error = rng.random((16, 16))
    m = {"relative_rmse": 0.124, "shadow_rmse": 3.25}
    fig = comparison_figure(
        ["ground truth", "14d", "SH-25"],
        [render] * 3,
        [env] * 3,
        crop=(2, 10, 2, 10),
        errors=[None, error, error],
        metrics=[None, m, m],
        negatives=[None, None, negative],
    )
    texts, frame = _texts(fig)
    strings = [t for t, _ in texts]
    assert "reference" not in strings  # no stray label in the ground truth's error cell
    titles = [t for t in strings if t.startswith(("14d", "SH-25"))]
    assert titles[0] == "14d\nrRMSE 12.4 %\nshadow-region error 325 %"
    assert titles[1].endswith("inset: ringing, 50 % of pixels < 0 (blue)")
    caption = [t for t in strings if t.startswith("rRMSE: relative RMSE")]
    assert len(caption) == 1 and "Shadow-region error" in caption[0]
    for text, box in texts:
        assert _inside(box, frame), text
    # The negative pixels are painted in the ringing colour in the SH-25 inset, not elsewhere.
    from probeopt.plot._comparison import NEGATIVE_COLOUR

    children = [c for a in fig.axes for c in a.child_axes]
    insets = [a for a in children if a.images and a.images[0].get_array().shape == (8, 16, 3)]
    shown = np.asarray(insets[2].images[0].get_array())
    assert (shown[:4] == NEGATIVE_COLOUR).all() and (shown[4:] == 128).all()
    assert (np.asarray(insets[1].images[0].get_array()) == 128).all()


@pytest.mark.parametrize(
    ("seconds", "text"),
    [(0.0, "<1 ms"), (4e-4, "<1 ms"), (0.0123456, "12.3 ms"), (0.5, "500 ms"), (2.3456, "2.35 s")],
)
def test_format_seconds(seconds, text):
    assert format_seconds(seconds) == text
