# m23_nn: see ../shared/DESIGN.md. Its sources arrive with their issue; until then an interface
# target so the layering (and what may link to what) is fixed from the start.
add_library(m23_nn INTERFACE)
target_link_libraries(m23_nn INTERFACE m23_tensor)
add_library(m23::nn ALIAS m23_nn)
