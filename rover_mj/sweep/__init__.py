"""Parameter sweeps over experiments, on Ray: cells of parameters, resumable, with intervals.

Above :mod:`rover_mj.mission`: a cell is a plain dict of parameters that runs exactly as
``rover-mj experiment`` with the same options would (:mod:`.cells`); cells run as Ray tasks
and each finished one is an atomic file (:mod:`.engine`; a local Ray ends with its sweep,
however that ends: :mod:`.reaper`); the statistics, tables and plots are in :mod:`.report`.
Ray is imported only when a sweep runs.
"""
