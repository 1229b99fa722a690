#include "texture/export.hpp"
