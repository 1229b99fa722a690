#include "texture/bake.hpp"
