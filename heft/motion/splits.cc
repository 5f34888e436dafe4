// Placeholder; implemented on its feature branch.
#include "heft/motion/splits.h"
