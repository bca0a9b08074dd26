"""Real rigs over OPC UA: the plant protocol served and spoken.

- :mod:`~rkctl.rig.server`: ``rkctl plant-server``: the true-plant simulator as an OPC UA
  server (one node per input, output and measurement, with units and ranges; lockstep or scaled real time).
- :mod:`~rkctl.rig.client`: :class:`OpcUaPlant`, a :class:`rkctl.sim.PlantIO` over OPC UA: paced
  samples, deadlines, status and timestamp checks, the plant's safe fallback, reconnect with back-off.
- :mod:`~rkctl.rig.connect`: ``rkctl connect``: a recorded run against it (the runner's recording plus timing).
- :mod:`~rkctl.rig.mapping`: which node carries which signal (a mapping file for a real server).
- :mod:`~rkctl.rig.certs`: self-signed certificates for Basic256Sha256 (tests, first set-ups).

Needs the optional dependency asyncua (``pip install 'rkctl[rig]'``); docs/rig.md.
"""

from rkctl.rig.client import OpcUaPlant, RigError, RigOptions, Security
from rkctl.rig.connect import ConnectedRun, run_connected, write_timing_csv
from rkctl.rig.mapping import NodeMap, NodeRef, default_mapping, load_mapping
from rkctl.rig.server import PlantServer, ServerConfig, ServerProcess, free_port, serve

__all__ = ["OpcUaPlant", "RigError", "RigOptions", "Security", "ConnectedRun", "run_connected", "write_timing_csv",
           "NodeMap", "NodeRef", "default_mapping", "load_mapping", "PlantServer", "ServerConfig", "ServerProcess", "free_port", "serve"]
