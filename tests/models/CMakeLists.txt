e3d_add_test(test_models
  SOURCES latent_test.cpp pixel_codec_test.cpp
  LIBS elevate3d_models)
e3d_add_test(test_patch_prior
  SOURCES patch_prior_test.cpp
  LIBS elevate3d_models OpenMP::OpenMP_CXX)
e3d_add_test(test_luminance_relief
  SOURCES luminance_relief_test.cpp
  LIBS elevate3d_models elevate3d_render elevate3d_geometry)
# The Open Inference Protocol layer, the tensor contract, the server of `elevate3d serve` and the
# remote backend's client over loopback (issue 8).
e3d_add_test(test_remote_protocol
  SOURCES remote_protocol_test.cpp
  LIBS elevate3d_remote)
e3d_add_test(test_remote_server
  SOURCES remote_server_test.cpp
  LIBS elevate3d_serve elevate3d_backends PkgConfig::HTTPLIB Threads::Threads)
# `elevate3d serve` under load (issue 19): bounded queue, 503 with Retry-After before the body,
# the client's retries after it, the request timeout and 413 from the headers.
e3d_add_test(test_serve_load
  SOURCES serve_load_test.cpp
  LIBS elevate3d_serve elevate3d_remote Threads::Threads)
