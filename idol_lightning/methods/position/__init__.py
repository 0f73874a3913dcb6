"""Position methods: trained position networks (IDOL, IONet, RoNIN), PDR, the stationary reference, TLIO and IDOL's jointly
fine-tuned network, each fed by any orientation source (:mod:`idol_lightning.methods.orientation.sources`).
Built from ``conf/methods/position.yaml`` by :func:`~idol_lightning.methods.registry.instantiate_methods`."""
from idol_lightning.methods.position.base import PositionMethod, initial_position
from idol_lightning.methods.position.joint import JointMethod
from idol_lightning.methods.position.learned import LearnedPositionMethod
from idol_lightning.methods.position.pdr import PdrMethod
from idol_lightning.methods.position.stationary import StationaryMethod
from idol_lightning.methods.position.tlio import TlioMethod, tlio_position_nees

__all__ = ["JointMethod", "LearnedPositionMethod", "PdrMethod", "PositionMethod", "StationaryMethod", "TlioMethod",
           "initial_position",
           "tlio_position_nees"]
