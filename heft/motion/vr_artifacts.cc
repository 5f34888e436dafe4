// Placeholder; implemented on its feature branch.
#include "heft/motion/vr_artifacts.h"
