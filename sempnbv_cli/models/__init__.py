"""The networks and matchers: point-cloud completion (`completion`: AdaPoinTr in plain PyTorch, its
checkpoints and the planners' `Completer`), stereo matching (`stereo`: OpenCV SGBM and the IGEV-family
network, checkpoints, inference), and the checkpoint plumbing both share (`weights`)."""
