#include "texture/atlas.hpp"
