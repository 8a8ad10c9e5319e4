"""Dataset builders: completion pairs and stereo pairs from rendered scenes, model splits, readers."""
