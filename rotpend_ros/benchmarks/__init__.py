"""Benchmarks: commands that measure and print figures and write JSON (never asserted):
``make demo`` (:mod:`demo`), ``make bench`` (:mod:`bench`, :mod:`bench_wire`) and the host's
own latency (:mod:`host_latency`)."""
