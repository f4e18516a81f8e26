"""The host side of the link: the hardware driver's logic and its I/O loop."""
