# m23_geometry: see ../shared/DESIGN.md. Its sources arrive with their issue; until then an interface
# target so the layering (and what may link to what) is fixed from the start.
add_library(m23_geometry INTERFACE)
target_link_libraries(m23_geometry INTERFACE m23_tensor)
add_library(m23::geometry ALIAS m23_geometry)
