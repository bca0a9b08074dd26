/* One controller struct, as an application allocates it: its .bss is the RAM it takes. */
#include "rkctl_ctrl.h"

RKCTL_PREFIX(ctrl) rkctl_size_probe;
