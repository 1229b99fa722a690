#pragma once
// Contact sheets: several images tiled into one labelled overview picture, for `render`, `eval`
// and the run directory.

#include <string>
#include <vector>

#include "core/image.hpp"

namespace e3d {

struct ContactSheetTile {
  Image image;        // any size and channel count; alpha is composited over white
  std::string label;  // drawn in a strip under the tile; may be empty
};

// Lays the tiles out row-major in `columns` columns, each tile scaled (area filter) to fit
// tile_size × tile_size keeping its aspect ratio, on a white RGB background with a gap of
// `gap` pixels. Throws InputError when there are no tiles or columns < 1.
Image make_contact_sheet(const std::vector<ContactSheetTile>& tiles, int columns,
                         int tile_size = 256, int gap = 8);

}  // namespace e3d
