// Placeholder; implemented on its feature branch.
#include "heft/motion/retarget.h"
