// Placeholder; implemented on its feature branch.
#include "heft/motion/reconstruction.h"
