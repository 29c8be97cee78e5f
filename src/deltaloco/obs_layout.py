"""The proprioceptive observation's layout, in one torch-free place (the env assembles it, the models
split it, the settings table reports its length without importing torch).

``PROPRIO_TERMS``: (name, length) in observation order; docs/architecture.md, "Observation layout".
"""

from __future__ import annotations

PROPRIO_TERMS: tuple[tuple[str, int], ...] = (
    ("projected_gravity", 3),
    ("base_ang_vel_b", 3),  # [rad/s]
    ("base_lin_vel_b", 3),  # [m/s]
    ("joint_pos_rel", 12),  # q - q_nom [rad]
    ("joint_vel", 12),  # [rad/s]
    ("prev_q_des_rel", 12),  # previous q_des - q_nom [rad]
    ("command", 3),  # (v_x, v_y) [m/s], omega_z [rad/s]
)
PROPRIO_DIM = sum(n for _, n in PROPRIO_TERMS)
"""Length of the proprioceptive observation ``p`` (48; the paper's ``d_p``)."""
