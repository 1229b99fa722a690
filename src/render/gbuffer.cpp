#include "render/gbuffer.hpp"
