"""The SemP-NBV paper's reference values, in one place: the tables and times our results are reported beside.

Nothing here is computed: these are the paper's published numbers, quoted so that every report, evaluation
and the system-time model compares against the same values. Keys name units: CD values ×1000 (m), Bad-x in %,
EPE in pixels, times in seconds.
"""

from __future__ import annotations

#: Table I (completion): (F-Score@1 cm, CD-l1 ×1000, CD-l2 ×1000) per class, for the combined model and the
#: individual per-class models.
PAPER_TABLE_I = {
    "combined": {"whole": (0.965, 2.568, 0.041), "leaf": (0.975, 2.243, 0.033),
                 "stem": (0.983, 1.379, 0.018), "flower": (0.987, 1.492, 0.021)},
    "individual": {"whole": (0.964, 2.632, 0.042), "leaf": (0.973, 2.286, 0.034),
                   "stem": (0.985, 1.297, 0.016), "flower": (0.985, 1.600, 0.026)},
}

#: Table II (stereo): Selective-IGEV by training set on the authors' synthetic test set
#: (Bad 0.5 / 2 / 4 / 5 %, EPE px).
PAPER_TABLE_II = {
    "KITTI 2012": (64.91, 16.88, 14.53, 13.79, 10.71),
    "KITTI 2015": (64.61, 16.54, 14.21, 13.42, 8.35),
    "Middlebury": (50.58, 8.77, 6.16, 5.29, 2.48),
    "Scene Flow": (51.28, 8.86, 6.77, 6.05, 3.37),
    "ETH3D": (52.59, 9.59, 6.28, 5.44, 2.34),
    "Synthetic (ours)": (17.47, 6.84, 4.82, 4.13, 1.10),
}

#: Table III: species id → (even-space observed points, WholeNBV observed points, improvement %) at 8 images.
PAPER_TABLE3 = {
    "amaryllis": (45280.8, 48509.3, 7.13), "boxwood": (108210.7, 136680.9, 26.31),
    "boston-fern": (17026.1, 18194.1, 6.86), "bigleaf-hydrangea": (99965.5, 110301.9, 10.34),
    "bog-marshcress": (11395.7, 12764.3, 12.01), "coltsfoot": (19846.5, 21166.3, 6.65),
    "common-fern": (43193.0, 48976.5, 13.39), "funnel-weed": (17240.5, 18493.9, 7.27),
    "gazania": (9916.3, 10604.5, 6.94), "indian-cress": (58413.2, 67344.6, 15.29),
    "paddle-plant": (16269.5, 18384.5, 13.00), "taro": (7598.0, 8954.2, 17.85),
}
#: Unweighted mean of Table III's improvements (%).
PAPER_TABLE3_MEAN_PCT = 11.9

#: System time per plant (s, §V.C.4): planner label → seconds (even:11 = even-space 8, even:4 = even-space 20).
PAPER_SYSTEM_S = {"even:11": 100.2, "whole": 145.7, "semp": 177.1, "even:4": 234.2}
#: The even-space system times by number of views, which the system-time model is fitted to.
PAPER_EVEN_SPACE_S = {8: PAPER_SYSTEM_S["even:11"], 20: PAPER_SYSTEM_S["even:4"]}

#: Fig. 6 anchors: WholeNBV with 8 images ≈ even-space with this many images, at 2 mm and 5 mm.
PAPER_EQUIVALENT_VIEWS = {"2mm": 20, "5mm": 14}
