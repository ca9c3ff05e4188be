"""Filters against ground truth: scores, ROC curves and the denoising benchmark.

- :mod:`dmt22.denoise.scoring`: TPR/TNR of a keep mask against each event's origin.
- :mod:`dmt22.denoise.metrics`: ROC, AUC, SNR and the no-ground-truth measures.
- :mod:`dmt22.denoise.bench`: ``dmt22 denoise-bench``, every denoiser over a corpus.
- :mod:`dmt22.denoise.plots`: its figures (needs matplotlib).

Nothing here is imported at ``import dmt22``.
"""
