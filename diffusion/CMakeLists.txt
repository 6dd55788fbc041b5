# m23_diffusion: noise schedules, q_sample, the x0 loss, DDPM/DDIM steps, classifier-free guidance
# and the sampling loop with its hooks (docs/ARCHITECTURE.md). It knows nothing of cameras or views:
# the Motion-2-to-3 pipeline that joins diffusion and geometry lives above both.
add_library(m23_diffusion STATIC
  schedule.cpp
  gaussian.cpp
  sampler.cpp
)
target_link_libraries(m23_diffusion PUBLIC m23_tensor)
add_library(m23::diffusion ALIAS m23_diffusion)
