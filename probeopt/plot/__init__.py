"""Matplotlib figures: pure functions that take data and an optional ``ax``.

Figures are built with `matplotlib.figure.Figure` directly (no pyplot state, no display).
"""

from ._comparison import comparison_figure as comparison_figure
from ._gallery import prior_gallery as prior_gallery
from ._history import plot_loss_history as plot_loss_history
from ._partition import cell_edges as cell_edges
from ._partition import partition_figure as partition_figure
from ._partition import plot_partition_3d as plot_partition_3d
from ._partition import plot_partition_map as plot_partition_map
from ._save import save_figure as save_figure
from ._sunpath import hour_marks as hour_marks
from ._sunpath import sun_path_label as sun_path_label
