"""ArduSub SITL, ArduPilot's own firmware as the stack's vehicle: its set-up (:mod:`sitl.setup`:
command line, ports, defaults file; :mod:`sitl.frame`: the scenario's frame; :mod:`sitl.wind`: the
current as ``SIM_WIND_*``), its process (:mod:`sitl.process`) and its truth bridge (:mod:`sitl.truth`).
How the stack flies it: README, "Flying ArduSub SITL"; the layering: docs/architecture.md.
"""


class ArdusubError(ValueError):
    """A scenario or option the ArduSub SITL vehicle cannot use; the message says why."""
