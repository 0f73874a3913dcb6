"""Quaternion algebra and manifold operators (Hamilton, scalar first, device -> world)."""
from idol_lightning.geometry.quaternion import (
    angle_error,
    boxminus,
    boxplus,
    canonical,
    from_rotmat,
    from_rotvec,
    from_yaw,
    identity,
    integrate_gyro,
    normalize,
    quat_conj,
    quat_exp,
    quat_log,
    quat_mul,
    quat_rotate,
    to_rotmat,
    to_rotvec,
    yaw_of,
)

__all__ = [
    "angle_error", "boxminus", "boxplus", "canonical", "from_rotmat", "from_rotvec", "from_yaw",
    "identity", "integrate_gyro", "normalize", "quat_conj", "quat_exp", "quat_log", "quat_mul",
    "quat_rotate", "to_rotmat", "to_rotvec", "yaw_of",
]
