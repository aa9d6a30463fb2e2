"""The clip store and its readers (DESIGN.md, "Stores").

- ``store.ClipStore``: versions, reads by number or tag, ``commit`` (``commit.py``), tags, ``scan``.
- ``arrays.read_arrays``: a version's frames as NumPy arrays, columnar.
- ``torch_dataset.WindowDataset``, ``splits``, ``sampler.SpeedBalancedSampler``: training input.
- ``queries``: histograms, exactly merged feature moments, content hashes, ``verify``.
- ``diff``, ``summary``, ``plots``, ``export``: what the ``runlab store`` commands show and write.

Submodules are imported on use, so ``import runlab.datasets`` costs nothing.
"""
