"""Reports from saved results only: `nbv` (`sempnbv compare`: Table III, Fig. 6–8 analogues, oracle
bounds, planning and system time) and `paper` (`sempnbv report`: Table I, Table II and every NBV section
in one Markdown and self-contained HTML page). Nothing here re-runs an experiment."""
