/*
 * The controller library embedded/rkctl_ctrl.c, compiled for the model this
 * FMU was exported for: fmu_config.h defines RKCTL_MODEL_HEADER (the generated
 * <model>_ctrl.h), which rkctl_ctrl.c expects on the command line otherwise.
 */
#include "fmu_config.h"
#include "rkctl_ctrl.c"
