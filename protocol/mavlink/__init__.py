"""MAVLink between the controller and the vehicle (docs/ICD.md, "MAVLink"), for both ends.

The controller (:mod:`services.controller.vehicle`) and the simulator (:mod:`sim.emulator`) build and
read every MAVLink message through this package, so both speak the same ArduSub dialect (MAVLink 2,
``ardupilotmega``). One module per concept, imported by name (this package re-exports nothing):

* :mod:`protocol.mavlink.link`: ids, connections, datagrams, .tlog records, signing, bytes codec;
* :mod:`protocol.mavlink.decode`: the frequent telemetry decoded without pymavlink's parser;
* :mod:`protocol.mavlink.ardusub`: ArduSub's tables: modes, type masks, frames, parameter types, depth;
* :mod:`protocol.mavlink.companion`: what the companion computer sends and reads;
* :mod:`protocol.mavlink.vehicle`: what the vehicle (the simulator's emulator) sends and reads.
"""

import os
import sys

os.environ["MAVLINK20"] = "1"  # before any module of the package imports pymavlink: MAVLink 2 framing
# pymavlink's mavutil, when imported, loads its default dialect, "all" (the largest module of all), and for
# PyInstaller's sake the MAVLink 1 "all" inside a try; every link here speaks MAVLink 2 ardupilotmega, so
# neither is loaded: 0.12 s of CPU and 10 MiB less in each process that speaks MAVLink (docs/performance.md)
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")
sys.modules.setdefault("pymavlink.dialects.v10.all", None)  # type: ignore[arg-type]
