"""Real rigs over OPC UA: the plant protocol served and spoken (docs/rig.md).

::

    rkctl connect (client)                                    rkctl plant-server, or a PLC (server)
      OpcUaPlant.read()   ── one Read ─────────────────────►   values + status + source timestamps
      ClosedLoop.step(m, r)
      OpcUaPlant.write(u) ── one Write [+ rig.Step] ───────►   inputs; lockstep: the plant advances

Client: :mod:`~rkctl.rig.plant` (:class:`OpcUaPlant`, a :class:`rkctl.sim.PlantIO`), built on
:mod:`~rkctl.rig.options` (:class:`RigOptions`, :class:`Security`), :mod:`~rkctl.rig.session` (one
connection) and :mod:`~rkctl.rig.node_checks` (its connect-time checks), :mod:`~rkctl.rig.link`
(reconnect state), :mod:`~rkctl.rig.io_thread` (the asyncio loop thread), :mod:`~rkctl.rig.pacing`
(per-sample alignment to the server's clock), :mod:`~rkctl.rig.quality`, :mod:`~rkctl.rig.restarts`
(gaps and restarts of the estimate) and :mod:`~rkctl.rig.timing`; :mod:`~rkctl.rig.connect` is
``rkctl connect``'s recorded run. Server: :mod:`~rkctl.rig.server` (:class:`PlantServer`),
:mod:`~rkctl.rig.server_config`, :mod:`~rkctl.rig.server_nodes`, :mod:`~rkctl.rig.access` (who may
write) and :mod:`~rkctl.rig.guard` (input checks, watchdog). Both:
:mod:`~rkctl.rig.protocol` (endpoints, node naming, units) and :mod:`~rkctl.rig.mapping` (which node
carries which signal). :mod:`~rkctl.rig.certs`: self-signed certificates for Basic256Sha256.

Needs the optional dependency asyncua (``pip install 'rkctl[rig]'``).
"""

from rkctl.rig.connect import ConnectedRun, run_connected
from rkctl.rig.mapping import NodeMap, NodeRef, default_mapping, load_mapping
from rkctl.rig.options import RigError, RigOptions, Security
from rkctl.rig.plant import OpcUaPlant
from rkctl.rig.server import PlantServer, serve
from rkctl.rig.server_config import ServerConfig
from rkctl.rig.timing import write_timing_csv

__all__ = ["OpcUaPlant", "RigError", "RigOptions", "Security", "ConnectedRun", "run_connected", "write_timing_csv",
           "NodeMap", "NodeRef", "default_mapping", "load_mapping", "PlantServer", "ServerConfig", "serve"]
