"""Stereo matching: the classical baseline (OpenCV SGBM) and a learned IGEV-family network in plain PyTorch."""
