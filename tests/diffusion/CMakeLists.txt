e3d_add_test(test_diffusion
  SOURCES schedule_test.cpp frequency_filter_test.cpp sampler_test.cpp exemplar_prior_test.cpp
  LIBS elevate3d_diffusion elevate3d_models)
