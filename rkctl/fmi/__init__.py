"""FMI 2.0 and 3.0 co-simulation: export a generated model as FMUs, and use an FMU as the true plant.

::

    from rkctl.fmi import export_fmus
    plant_fmu, ctrl_fmu = export_fmus("tts", "out")        # out/tts_plant.fmu, out/tts_narma_l2.fmu (FMI 2.0)
    export_fmus("tts", "out3", fmi_version=3)              # the same FMUs in FMI 3.0
    plant = FmuPlant(plant_fmu, "tts", Ts=1.0)             # an FMI 2.0 or 3.0 FMU; needs FMPy (pip install fmpy)

See docs/fmi.md.
"""

from rkctl.fmi.export import export_fmus
from rkctl.fmi.plant import FmuPlant

__all__ = ["export_fmus", "FmuPlant"]
