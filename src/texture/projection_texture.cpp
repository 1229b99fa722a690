#include "texture/projection_texture.hpp"
