#include "models/luminance_relief.hpp"
