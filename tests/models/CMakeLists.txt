e3d_add_test(test_models
  SOURCES latent_test.cpp pixel_codec_test.cpp
  LIBS elevate3d_models)
e3d_add_test(test_patch_prior
  SOURCES patch_prior_test.cpp
  LIBS elevate3d_models OpenMP::OpenMP_CXX)
e3d_add_test(test_luminance_relief
  SOURCES luminance_relief_test.cpp
  LIBS elevate3d_models elevate3d_render elevate3d_geometry)
# The tensor contract (issue 8), and the server of `elevate3d serve` with the remote backend's
# client over loopback.
e3d_add_test(test_remote_contract
  SOURCES remote_contract_test.cpp
  LIBS elevate3d_remote)
e3d_add_test(test_remote_server
  SOURCES remote_server_test.cpp
  LIBS elevate3d_serve elevate3d_backends PkgConfig::HTTPLIB Threads::Threads)
