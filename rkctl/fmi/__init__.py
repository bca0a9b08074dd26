"""FMI 2.0 co-simulation: export a generated model as FMUs.

::

    from rkctl.fmi import export_fmus
    plant_fmu, ctrl_fmu = export_fmus("tts", "out")        # out/tts_plant.fmu, out/tts_narma_l2.fmu

See docs/fmi.md.
"""

from rkctl.fmi.export import export_fmus

__all__ = ["export_fmus"]
