"""Motion generators: the CMG (RuN), a GMP-like CVAE baseline, their training, metrics, export.

Entry points:

- ``train_cmg.Trainer`` / stage ``train-cmg``: scheduled-sampling training with exact resume.
- ``eval_cmg.evaluate_generator`` / stage ``eval-cmg``: the generator metrics of docs/metrics.md.
- ``inference.CMGRuntime``: batched per-environment runtime for a simulator.
- ``export.export_onnx``: ONNX export of one step, checked against torch with onnxruntime.
- ``checkpoint.load_generator``: a trained generator from its ``generator.pt``.
"""
