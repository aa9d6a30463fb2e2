"""Readers of human and robot motion: files, body models, skeletons, resampling; ``export``
writes a store version's clips back out as robot motion files."""
