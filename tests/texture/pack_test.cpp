#include "texture/pack.hpp"
