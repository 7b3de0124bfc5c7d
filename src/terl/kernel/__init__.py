"""The compiled equations of the four models (TERL, TERLs, EXP, SIM): eq. 1's features
(:mod:`~terl.kernel.features`), eqs. 2-23 and the freezing and copying rules
(:mod:`~terl.kernel.equations`), and each model's parameters and initial state
(:mod:`~terl.kernel.models`).  Plain functions over NumPy arrays, compiled with Numba
(:mod:`terl._jit`); the public agent (:class:`terl.TERL`) and every trial loop call them."""
