"""The `score` benchmark: figures of merit and a robustness table for every controller.

:mod:`.presets` the named controllers (``config/controllers/*.yaml``), :mod:`.conditions` the
robustness table's rows, :mod:`.disturbed` the simulator that applies them, :mod:`.metrics` the
figures of merit of a run, :mod:`.cases` the seeded cases of a benchmark, :mod:`.runner` their
runs on a study executor (:mod:`rotpend_ros.core.studies.executor`).
"""
