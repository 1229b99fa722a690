#include "run_cli.hpp"
