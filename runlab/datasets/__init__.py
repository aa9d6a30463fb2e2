"""The clip store and its readers (docs/conventions.md, "The clip store").

- ``store.ClipStore``: versions, reads by number or tag, ``commit`` (``commit.py``), tags, ``scan``.
- ``arrays.read_arrays``: a version's frames as NumPy arrays, columnar.
- ``torch_dataset.WindowDataset``, ``splits``, ``sampler.SpeedBalancedSampler``: training input.
- ``queries``: histograms, exactly merged feature moments, content hashes, ``verify``.
- ``diff``, ``summary``, ``plots``: what the ``runlab store`` commands show (``store export``
  writes motion files with ``runlab.pipeline.sources.export``, which knows the formats).

Submodules are imported on use, so ``import runlab.datasets`` costs nothing.
"""
