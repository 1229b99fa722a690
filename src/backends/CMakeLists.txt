# Model backends (DESIGN.md section 8): one Backend per run, picked by name (registry.cpp), above
# the models (src/models/), the sampler's options (src/diffusion/) and the renderer (the identity
# and reference backends read the view's render).
add_library(elevate3d_backends STATIC
  registry.cpp
  builtin.cpp
  remote.cpp
  identity.cpp
  reference.cpp
  doctor.cpp
)
target_link_libraries(elevate3d_backends
  PUBLIC elevate3d_models elevate3d_diffusion elevate3d_remote elevate3d_render)
