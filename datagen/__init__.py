"""trailer-twin: datagen.

Excitation (``datagen.excitation``) + per-trajectory randomisation (``datagen.config``) -> parallel
rollouts in the twin (``datagen.rollout``, ``datagen.generate``) -> HDF5 schema v1 (``datagen.io``),
with coverage statistics (``datagen.coverage``). CLI: ``python -m datagen`` (``datagen.cli``).
Submodules are imported on demand so ``import datagen.io`` stays light.
"""
