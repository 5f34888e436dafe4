// Placeholder; implemented on its feature branch.
#include <gtest/gtest.h>
