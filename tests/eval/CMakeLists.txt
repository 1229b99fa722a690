e3d_add_test(test_eval
  SOURCES degrade_test.cpp gap_closed_test.cpp
  LIBS elevate3d_eval)

# On the spot example: needs the OBJ reader and the renderer.
e3d_add_test(test_eval_spot
  SOURCES degrade_spot_test.cpp
  LIBS elevate3d_eval elevate3d_io elevate3d_render)

# PSNR, SSIM, BRISQUE, RAPSD: synthetic fixtures plus the repo's own textures.
e3d_add_test(test_image_metrics
  SOURCES image_metrics_test.cpp
  LIBS elevate3d_eval opencv_core opencv_imgproc opencv_imgcodecs)

# Evaluation protocol (issue 7): geometry metrics on analytic fixtures; the whole protocol on
# spot and spheres at reduced resolution, with the report files.
e3d_add_test(test_geometry_metrics
  SOURCES geometry_metrics_test.cpp
  LIBS elevate3d_eval)
e3d_add_test(test_evaluate
  SOURCES evaluate_test.cpp
  LIBS elevate3d_eval elevate3d_io nlohmann_json::nlohmann_json)
