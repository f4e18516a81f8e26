"""The host side of the link: the hardware driver's logic, its I/O loop, and the map of the
device clock onto the host's."""
