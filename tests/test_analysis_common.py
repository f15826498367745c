"""jaxflock.analysis.common: the one number formatter (analyses and report) and figure tail."""
import math
import os

import numpy as np

from jaxflock.analysis.common import fmt, fmt_ci, save_figure


def test_fmt_ci_is_nan_safe_in_the_value_and_the_bounds():
    assert fmt_ci(1.955, (1.9, 2.014)) == "1.96 [1.90, 2.01]"
    assert fmt_ci(np.float32(150.04), [140.0, 160.26], 1) == "150.0 [140.0, 160.3]"
    assert fmt_ci(17.0, (math.nan, math.inf), 0) == "17 [n/a, n/a]"
    assert fmt_ci(None, (1.0, 2.0)) == "n/a [1.00, 2.00]"
    assert fmt_ci(math.nan, None) == "n/a"
    assert fmt(None) == fmt(-math.inf) == "n/a" and fmt(2.345, 1) == "2.3"


def test_save_figure_makes_the_folder_titles_and_closes(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    path = str(tmp_path / "new" / "f.png")
    assert save_figure(fig, path, title="a title") == path
    assert os.path.getsize(path) > 0 and fig._suptitle.get_text() == "a title"
    assert fig.number not in plt.get_fignums()
