"""Every estimation method behind one interface (:class:`~idol_lightning.methods.base.Method`):
orientation methods in :mod:`idol_lightning.methods.orientation`, position methods in
:mod:`idol_lightning.methods.position`, both built from config by :mod:`idol_lightning.methods.registry`.
All return a :class:`~idol_lightning.methods.base.MethodOutput` that the runner
(:mod:`idol_lightning.evaluation.runner`) writes in the common prediction format.
"""
from idol_lightning.methods.base import Method, MethodOutput

__all__ = ["Method", "MethodOutput"]
