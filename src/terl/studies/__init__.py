"""Studies: many runs and their report in one command (``terl reproduce``, ``terl ablate``,
``terl sweep``), the layer above :mod:`terl.analysis`, which reads what
:mod:`terl.experiments` writes."""
