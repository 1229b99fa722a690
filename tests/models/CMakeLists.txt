e3d_add_test(test_models
  SOURCES latent_test.cpp pixel_codec_test.cpp
  LIBS elevate3d_models)
