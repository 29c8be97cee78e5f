"""PPO with smoothness regularisation and encoder sharing, the training runner and its loggers."""

from deltaloco.rl.ppo import SmoothPPO, smoothness_loss

__all__ = ["SmoothPPO", "smoothness_loss"]
