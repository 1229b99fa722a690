#pragma once
// A camera with an explicit orthographic half extent (instead of fit_camera's fitted zoom), for
// tests that need exact pixel sizes. Shared by the render, geometry and texture tests.

#include "core/camera.hpp"

namespace e3d::testing_fixture {

inline Camera make_camera(double yaw, double pitch, int size, double half_extent) {
  Camera c;
  c.yaw_deg = yaw;
  c.pitch_deg = pitch;
  c.width = size;
  c.height = size;
  c.half_extent = half_extent;
  return c;
}

}  // namespace e3d::testing_fixture
