// Placeholder; implemented on its feature branch.
#include "heft/motion/motion_library.h"
