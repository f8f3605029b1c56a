"""Files: robot files, measurement CSVs and figures (`cr_jax.plotting.save_figure`)."""

from __future__ import annotations

import cr_jax


def test_save_figure_returns_the_path_it_wrote(tmp_path):
    """matplotlib appends `.png` to a name without an extension; the returned path says so."""
    fig, _ = cr_jax.plotting.new_figure(1)
    written = cr_jax.plotting.save_figure(fig, tmp_path / "shape")
    assert written == tmp_path / "shape.png" and written.is_file()
    assert cr_jax.plotting.save_figure(fig, tmp_path / "a.svg") == tmp_path / "a.svg"
