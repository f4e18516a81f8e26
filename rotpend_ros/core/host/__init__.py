"""The host side of the link: the hardware driver's logic (driver.py, with its settings, faults
and counter checks beside it), its I/O loop, and the map of the device clock onto the host's."""
