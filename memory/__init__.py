"""Patch memory and capped training sets (imports ``classifiers`` at most).

- :mod:`memory.patch_memory`: :class:`~memory.patch_memory.PatchMemory`, the world grid of
  20 cm patches with their observations from several ranges;
- :mod:`memory.buffers`: :class:`~memory.buffers.TrainingBuffer`, at most 400 samples per class
  and mode, oldest forgotten first;
- :mod:`memory.sampling`: :func:`~memory.sampling.sample_training_data`, the capped per-class
  sampling of labelled images (hand-trained classifiers).
"""
