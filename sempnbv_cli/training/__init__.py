"""Training and evaluation of both networks: the completion and stereo training stages, their schedules,
multi-process (DDP) plumbing and shared helpers, and the evaluations behind the paper's Table I
(`evaluate`, eval-completion) and Table II (`stereo_eval`, eval-stereo), plus the completion figure. The
checkpoint formats live with the models (`sempnbv_cli.models`).
"""
