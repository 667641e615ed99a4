"""Robot-PC side of mjx-reach: imports only NumPy, dynamixel-sdk (with its pyserial) and the
standard library."""

from hardware.config import ConfigError, RobotConfig, load_config
from hardware.policy import Policy, PolicyFileError, load_policy

__all__ = ["ConfigError", "Policy", "PolicyFileError", "RobotConfig", "load_config", "load_policy"]
