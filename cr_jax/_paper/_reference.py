"""What the paper reports (Rone & Ben-Tzvi 2014), and the settings of its case studies that the
reproduction repeats."""

from __future__ import annotations

#: Table II of the paper: maximum subsegment tension error (%) after iteration 1..9.
PAPER_TABLE2 = (33.47, 5.059, 0.5028, 3.788e-2, 2.338e-3, 1.241e-4, 5.867e-6, 2.524e-7, 1.049e-8)
#: The paper's subsegment of the largest error (all iterations): the last one.
PAPER_TABLE2_SUBSEGMENT = 8
#: What the paper reports for its dynamics (Sections V-B..V-D, VI-A, VI-B).
PAPER_DYNAMICS = {
    "zero_drop_s": 0.1342,
    "zero_spring_up_s": 0.1036,
    "fft_peaks_hz": (3.6621, 4.5776),
    "zero_dynamic_vs_fea_percent": 0.5188,
    "zero_static_vs_fea_percent": 0.4848,
    "cable1_down_s_text": 0.02682,
    "cable1_up_s_text": 0.14292,
    "cable1_down_s_caption": 0.0659,
    "cable1_up_s_caption": 0.0988,
    "cable2_steady_error_percent": 2.0926,
    "cable2_steady_error_disk": 5,
}

FIG17_TENSIONS = (2.5, 5.0, 7.5, 10.0)  # N in cable 1, Fig. 17
FRICTION_MODES = ("none", "loading", "unloading")
STEP_TENSION = 5.0  # N, the paper's actuated case studies
SUBSEGMENTS = (2, 4, 6, 8)  # the paper's plotted subsegments (1-based)
N_FRAMES = 7  # frames per time-lapse panel, as in Figs. 7 and 9
