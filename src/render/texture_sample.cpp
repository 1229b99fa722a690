#include "render/texture_sample.hpp"
