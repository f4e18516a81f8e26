"""Byte and frame transports to the device, the pty bridge, the link description."""
