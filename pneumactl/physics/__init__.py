"""Pure functions in SI, one per relation of the dissertation.

Equation numbers restart in each chapter of the dissertation, so every citation
names its chapter: ``# Eq. (9), ch. II``.
"""
