// Placeholder; implemented on its feature branch.
#include "heft/motion/csv_import.h"
