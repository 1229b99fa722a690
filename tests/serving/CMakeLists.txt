# The Open Inference Protocol's message layer (issue 8).
e3d_add_test(test_protocol
  SOURCES protocol_test.cpp
  LIBS elevate3d_serving)
# `elevate3d serve` under load (issue 19): bounded queue, 503 with Retry-After before the body,
# the client's retries after it, the request timeout and 413 from the headers.
e3d_add_test(test_serve_load
  SOURCES serve_load_test.cpp
  LIBS elevate3d_serve elevate3d_serving Threads::Threads)
