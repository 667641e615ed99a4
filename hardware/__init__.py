"""Robot-PC side of mjx-reach: imports only NumPy, dynamixel-sdk and the standard library."""

from hardware.policy import Policy, PolicyFileError, load_policy

__all__ = ["Policy", "PolicyFileError", "load_policy"]
