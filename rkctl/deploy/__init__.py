"""Deployment: the generated controller as a stand-alone C folder (``rkctl export-c``)."""

from rkctl.deploy.export_c import export_c

__all__ = ["export_c"]
