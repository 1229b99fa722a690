#include "geometry/fusion.hpp"
