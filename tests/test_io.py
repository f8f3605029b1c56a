"""Files: robot files, measurement CSVs and figures (`cr_jax.plotting.save_figure`)."""

from __future__ import annotations

import re

import numpy as np
import pytest

import cr_jax


def test_save_figure_returns_the_path_it_wrote(tmp_path):
    """matplotlib appends `.png` to a name without an extension; the returned path says so."""
    fig, _ = cr_jax.plotting.new_figure(1)
    written = cr_jax.plotting.save_figure(fig, tmp_path / "shape")
    assert written == tmp_path / "shape.png" and written.is_file()
    assert cr_jax.plotting.save_figure(fig, tmp_path / "a.svg") == tmp_path / "a.svg"


# -- measurement CSVs ------------------------------------------------------------------------------
ROBOT = cr_jax.paper_robot()
HEADER = "T1_N,T2_N,T3_N,friction,tip_x_m,tip_y_m,tip_z_m"


def test_csv_with_a_byte_order_mark_and_capitalised_friction(tmp_path):
    """Issue 13, defect 11: Excel's "CSV UTF-8" starts with a BOM, which hid the T1_N column;
    friction values (and the column name) are read in any letter case."""
    path = tmp_path / "excel.csv"
    text = ("T1_N,T2_N,T3_N,Friction,tip_x_m,tip_y_m,tip_z_m\r\n2,0,0,Loading,0.01,0,0.23\r\n"
            "3,0,0,UNLOADING,0.02,0,0.22\r\n4,0,0,none,0.03,0,0.21\r\n")
    path.write_bytes(text.encode("utf-8-sig"))
    data = cr_jax.read_measurements(path, ROBOT)
    assert data.friction_labels == ["loading", "unloading", "none"]
    np.testing.assert_allclose(data.tensions[:, 0], [2.0, 3.0, 4.0])
    np.testing.assert_allclose(data.positions[1, 0], [0.02, 0.0, 0.22])


def test_binary_csv_error_names_the_file(tmp_path):
    path = tmp_path / "photo.csv"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe" * 10)
    with pytest.raises(ValueError, match=r"photo\.csv: not a UTF-8 text \(CSV\) file") as info:
        cr_jax.read_measurements(path, ROBOT)
    assert "\n" not in str(info.value)


def test_csv_module_errors_name_the_file(tmp_path):
    path = tmp_path / "long.csv"
    path.write_text(f"{HEADER}\n2,0,0,\"{'x' * 200_000}\",0.01,0,0.23\n")
    with pytest.raises(ValueError, match=r"long\.csv: not a readable CSV file"):
        cr_jax.read_measurements(path, ROBOT)


@pytest.mark.parametrize(("row", "match"), [
    ("2,0,0,loading,abc,0,0.23", "line 5, column tip_x_m: 'abc' is not a number"),
    ("2,0,0,loading,nan,0,0.23", "line 5, column tip_x_m: missing or non-finite"),
    ("2,0,0,loading,,0,0.23", "line 5, column tip_x_m: missing value"),
    ("2,0,x,loading,0.01,0,0.23", "line 5, column T3_N: 'x' is not a number"),
    ("2,-1,0,loading,0.01,0,0.23", "line 5: negative tension"),
    ("2,0,0,sticking,0.01,0,0.23", "line 5, column friction: 'sticking'"),
    ("2,0,0,loading,0.01,0", "line 5 has 6 fields"),
])
def test_csv_errors_name_the_file_and_its_line_number(tmp_path, row, match):
    """Issue 13, defect 13: "row 5" in some messages, "line 3" in others; now always "line N",
    the file's line number (comments and blank lines counted)."""
    path = tmp_path / "bad.csv"
    path.write_text(f"# provenance\n{HEADER}\n\n2,0,0,loading,0.01,0,0.23\n{row}\n")
    with pytest.raises(ValueError, match=re.escape(f"{path}: {match}")):
        cr_jax.read_measurements(path, ROBOT)
