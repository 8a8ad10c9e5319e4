"""Learned models: point-cloud completion (AdaPoinTr, :mod:`sempnbv_cli.models.completion`)."""
