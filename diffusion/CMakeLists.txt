# m23_diffusion: see ../shared/DESIGN.md. Its sources arrive with their issue; until then an interface
# target so the layering (and what may link to what) is fixed from the start.
add_library(m23_diffusion INTERFACE)
target_link_libraries(m23_diffusion INTERFACE m23_nn)
add_library(m23::diffusion ALIAS m23_diffusion)
