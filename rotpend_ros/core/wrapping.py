"""Modular arithmetic of wrapping hardware counters and sequence numbers."""


def wrap_delta(new: int, old: int, bits: int) -> int:
    """Signed distance from ``old`` to ``new`` on a ``bits``-bit wrapping counter.

    Parameters
    ----------
    new, old : int
        Counter values (any integers; only their residues modulo 2**bits matter).
    bits : int
        Counter width in bits.

    Returns
    -------
    int
        The representative of ``new - old`` modulo 2**bits in [-2**(bits-1), 2**(bits-1)).
    """
    half = 1 << (bits - 1)
    return ((new - old + half) & ((1 << bits) - 1)) - half
