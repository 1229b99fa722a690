#include "eval/degrade.hpp"
