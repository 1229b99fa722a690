#include "geometry/simplify.hpp"
